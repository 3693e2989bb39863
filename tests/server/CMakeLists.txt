# Unit tests of mugshotd's own pieces that need no network, linked against
# the server library.
mugshot_add_test(thread_pool_test
  SOURCES thread_pool_test.cc
  LIBS mugshot::server
  LABELS server
  TSAN)
# LoadModels and the other startup steps against a real SQLite file.
mugshot_add_test(startup_test
  SOURCES startup_test.cc
  LIBS mugshot::server PkgConfig::SQLITE3 spdlog::spdlog
  LABELS server
  TSAN)
# Frame decoding with and without its helper thread.
mugshot_add_test(convert_test
  SOURCES convert_test.cc
  LIBS mugshot::server spdlog::spdlog
  LABELS server
  TSAN)
# The object-name rule and the escaping of client text in logs.
mugshot_add_test(text_test
  SOURCES text_test.cc
  LIBS mugshot::server
  LABELS server)

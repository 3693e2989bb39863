# Unit tests of mugshotd's own pieces that need no network (the server is an
# executable, so a test compiles the source it covers).
mugshot_add_test(thread_pool_test
  SOURCES thread_pool_test.cc ${PROJECT_SOURCE_DIR}/server/thread_pool.cc
  LIBS Threads::Threads
  LABELS server)
target_include_directories(thread_pool_test PRIVATE ${PROJECT_SOURCE_DIR}/server)
# LoadModels and the other startup steps against a real SQLite file.
mugshot_add_test(startup_test
  SOURCES startup_test.cc ${PROJECT_SOURCE_DIR}/server/startup.cc
    ${PROJECT_SOURCE_DIR}/server/convert.cc
  LIBS mugshot::proto mugshot::core mugshot::wire mugshot::db spdlog::spdlog
    PkgConfig::SQLITE3 Threads::Threads
  LABELS server)
target_include_directories(startup_test PRIVATE ${PROJECT_SOURCE_DIR}/server)
# Frame decoding with and without its helper thread.
mugshot_add_test(convert_test
  SOURCES convert_test.cc ${PROJECT_SOURCE_DIR}/server/convert.cc
  LIBS mugshot::proto mugshot::core mugshot::wire spdlog::spdlog
    Threads::Threads
  LABELS server)
target_include_directories(convert_test PRIVATE ${PROJECT_SOURCE_DIR}/server)

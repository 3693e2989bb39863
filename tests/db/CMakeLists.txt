# Tests for db (owned by its implementer). SQLite is linked directly so the
# tests can inspect the file through an independent raw connection.
mugshot_add_test(database_test
  SOURCES database_test.cc
  LIBS mugshot::db PkgConfig::SQLITE3 Threads::Threads
  LABELS db
  TSAN)

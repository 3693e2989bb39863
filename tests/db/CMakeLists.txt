# Tests for db (owned by its implementer). SQLite is linked directly so the
# tests can inspect the file through an independent raw connection; core for
# the classifier, whose descriptor rules the store's must match.
mugshot_add_test(database_test
  SOURCES database_test.cc
  LIBS mugshot::db mugshot::core PkgConfig::SQLITE3 Threads::Threads
  LABELS db
  TSAN)

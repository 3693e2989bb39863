# Tests for db (owned by its implementer). SQLite is linked directly so the
# tests can inspect the file through an independent raw connection; core for
# the classifier, whose descriptor rules the store's must match.
mugshot_add_test(database_test
  SOURCES database_test.cc
  LIBS mugshot::db mugshot::core PkgConfig::SQLITE3 Threads::Threads
  LABELS db
  TSAN)

# Files written by released versions (tests/db/golden), opened by this one.
mugshot_add_test(release_compat_test
  SOURCES release_compat_test.cc
  LIBS mugshot::db
  LABELS db)

# mugshot::db - the SQLite model store. SQLite is PRIVATE: database.h hides it.
# mugshot::core is PRIVATE too: the store calls its ValidateDescriptor, and
# database.h needs only core's PCL-free headers (descriptor.h, status.h).
add_library(mugshot_db
  src/database.cc
  src/schema.cc
  src/statement.cc
  src/view_rows.cc
  src/view_store.cc
  src/change_log.cc
)
add_library(mugshot::db ALIAS mugshot_db)
target_include_directories(mugshot_db PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${CMAKE_SOURCE_DIR}/core/include>)
target_link_libraries(mugshot_db
  PRIVATE mugshot::core PkgConfig::SQLITE3 nlohmann_json::nlohmann_json
          Threads::Threads)
target_compile_options(mugshot_db PRIVATE -Wall -Wextra)

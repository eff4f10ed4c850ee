# The episode store (docs/store.md): the interface, its SQL implementation
# on SQLite (Debian's libsqlite3) and PostgreSQL (Debian's libpqxx), the
# feedback rules and the recorder's queue and writer thread. No gRPC: the
# CLI's export and promote link it too.
find_package(SQLite3 REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PQXX REQUIRED IMPORTED_TARGET libpqxx)
add_library(wentwrong_store
  feedback.cc
  history.cc
  postgres_backend.cc
  recorder.cc
  sql_episode_store.cc
  sql_summary.cc
  sqlite_backend.cc)
target_link_libraries(wentwrong_store
  PUBLIC wentwrong_proto absl::status absl::statusor prometheus-cpp::core
  PRIVATE SQLite::SQLite3 PkgConfig::PQXX absl::strings absl::str_format
          Threads::Threads)

# Recorded episodes as a data set folder (engine/data's format), for
# `wentwrong export` and `wentwrong promote`.
add_library(wentwrong_store_export export.cc)
target_link_libraries(wentwrong_store_export
  PUBLIC wentwrong_store wentwrong_data
  PRIVATE absl::strings absl::str_format)

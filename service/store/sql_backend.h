// The little the episode store needs of a SQL database, so that one
// implementation of the store (sql_episode_store.cc) runs on SQLite and on
// PostgreSQL. Statements are written with $1, $2, ... placeholders; each
// back end binds them its own way.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace wentwrong::store {

// A parameter or a result cell: NULL, an integer, a real, text or bytes.
struct SqlValue {
  struct Blob {
    std::string bytes;
  };
  std::variant<std::monostate, int64_t, double, std::string, Blob> value;

  static SqlValue Null() { return {}; }
  static SqlValue Int(int64_t v) { return {v}; }
  static SqlValue Real(double v) { return {v}; }
  static SqlValue Text(std::string v) { return {std::move(v)}; }
  static SqlValue Bytes(std::string v) { return {Blob{std::move(v)}}; }

  bool is_null() const { return value.index() == 0; }
  // The cell as each type; a NULL or a cell of another type gives 0 or "".
  int64_t AsInt() const;
  double AsReal() const;  // an integer cell converts
  const std::string& AsText() const;
  const std::string& AsBytes() const;
};
using SqlRow = std::vector<SqlValue>;

// Runs statements inside one transaction.
class SqlExecutor {
 public:
  virtual ~SqlExecutor() = default;
  // Runs `sql` with `params` bound to $1.. and returns its rows.
  // Unavailable when the connection broke, Internal for a statement the
  // database refused (its message).
  [[nodiscard]] virtual absl::StatusOr<std::vector<SqlRow>> Exec(
      std::string_view sql, const std::vector<SqlValue>& params = {}) = 0;
};

// What differs in the schema's text between the back ends.
struct SqlDialect {
  std::string name;         // "sqlite", "postgresql"
  std::string primary_key;  // an auto-increasing 64-bit id column's type
  std::string blob;         // the bytes column type
  // Run first in a migration's transaction so that replicas starting
  // together migrate one at a time (empty: the transaction is exclusive).
  std::string migration_lock;
};

// One connection. Not thread-safe: the store serialises calls.
class SqlBackend {
 public:
  virtual ~SqlBackend() = default;
  virtual const SqlDialect& dialect() const = 0;
  // Runs `body` in a transaction, committed when it returns OK and rolled
  // back otherwise (the body's error is returned). Connects first when not
  // connected; a broken connection is dropped, to be made anew next time.
  [[nodiscard]] virtual absl::Status InTransaction(
      const std::function<absl::Status(SqlExecutor&)>& body) = 0;
};

// sqlite:PATH. The file is opened (created with its folder) at the first
// transaction.
std::unique_ptr<SqlBackend> NewSqliteBackend(std::string path);
// A libpq connection URI (postgresql://user@host:port/db?...); a
// connect_timeout of 5 s is added unless the URI has one.
std::unique_ptr<SqlBackend> NewPostgresBackend(std::string uri);

}  // namespace wentwrong::store

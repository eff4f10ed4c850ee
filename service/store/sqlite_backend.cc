// SqlBackend on an SQLite file (Debian's libsqlite3): WAL journal, a busy
// timeout for other processes on the same file, $N placeholders as ?N.
#include <sqlite3.h>

#include <filesystem>
#include <string>
#include <system_error>
#include <utility>

#include "absl/strings/str_format.h"
#include "service/store/sql_backend.h"

namespace wentwrong::store {
namespace {

// SQLite reads ?NNN as the NNN-th parameter; $NNN would be a named one.
std::string Placeholders(std::string_view sql) {
  std::string out(sql);
  for (char& c : out) {
    if (c == '$') c = '?';
  }
  return out;
}

class SqliteExecutor final : public SqlExecutor {
 public:
  SqliteExecutor(sqlite3* db, std::string path)
      : db_(db), path_(std::move(path)) {}

  absl::StatusOr<std::vector<SqlRow>> Exec(
      std::string_view sql, const std::vector<SqlValue>& params) override {
    const std::string text = Placeholders(sql);
    sqlite3_stmt* stmt = nullptr;
    if (int rc = sqlite3_prepare_v2(
            db_, text.c_str(), static_cast<int>(text.size()), &stmt, nullptr);
        rc != SQLITE_OK) {
      return Error(rc);
    }
    std::vector<SqlRow> rows;
    absl::Status status = Bind(stmt, params);
    while (status.ok()) {
      const int rc = sqlite3_step(stmt);
      if (rc == SQLITE_DONE) break;
      if (rc != SQLITE_ROW) {
        status = Error(rc);
        break;
      }
      rows.push_back(Row(stmt));
    }
    sqlite3_finalize(stmt);
    if (!status.ok()) return status;
    return rows;
  }

  absl::Status Error(int rc) const {
    const std::string message = absl::StrFormat(
        "sqlite:%s: %s (%s)", path_, sqlite3_errmsg(db_), sqlite3_errstr(rc));
    // The file itself is unusable (not a database, unwritable, busy,
    // full): the store is down, not the statement wrong.
    switch (rc & 0xff) {
      case SQLITE_NOTADB:
      case SQLITE_CORRUPT:
      case SQLITE_CANTOPEN:
      case SQLITE_READONLY:
      case SQLITE_IOERR:
      case SQLITE_BUSY:
      case SQLITE_LOCKED:
      case SQLITE_FULL:
      case SQLITE_PERM:
        return absl::UnavailableError(message);
      default:
        return absl::InternalError(message);
    }
  }

 private:
  absl::Status Bind(sqlite3_stmt* stmt,
                    const std::vector<SqlValue>& params) const {
    for (size_t i = 0; i < params.size(); ++i) {
      const int index = static_cast<int>(i + 1);
      const auto& v = params[i].value;
      int rc = SQLITE_OK;
      if (std::holds_alternative<std::monostate>(v)) {
        rc = sqlite3_bind_null(stmt, index);
      } else if (const int64_t* n = std::get_if<int64_t>(&v)) {
        rc = sqlite3_bind_int64(stmt, index, *n);
      } else if (const double* d = std::get_if<double>(&v)) {
        rc = sqlite3_bind_double(stmt, index, *d);
      } else if (const std::string* s = std::get_if<std::string>(&v)) {
        rc = sqlite3_bind_text64(stmt, index, s->data(), s->size(),
                                 SQLITE_TRANSIENT, SQLITE_UTF8);
      } else {
        const std::string& b = std::get<SqlValue::Blob>(v).bytes;
        rc = sqlite3_bind_blob64(stmt, index, b.data(), b.size(),
                                 SQLITE_TRANSIENT);
      }
      if (rc != SQLITE_OK) return Error(rc);
    }
    return absl::OkStatus();
  }

  static SqlRow Row(sqlite3_stmt* stmt) {
    SqlRow row;
    const int n = sqlite3_column_count(stmt);
    row.reserve(static_cast<size_t>(n));
    for (int c = 0; c < n; ++c) {
      switch (sqlite3_column_type(stmt, c)) {
        case SQLITE_INTEGER:
          row.push_back(SqlValue::Int(sqlite3_column_int64(stmt, c)));
          break;
        case SQLITE_FLOAT:
          row.push_back(SqlValue::Real(sqlite3_column_double(stmt, c)));
          break;
        case SQLITE_TEXT:
          row.push_back(SqlValue::Text(std::string(
              reinterpret_cast<const char*>(sqlite3_column_text(stmt, c)),
              static_cast<size_t>(sqlite3_column_bytes(stmt, c)))));
          break;
        case SQLITE_BLOB: {
          const void* data = sqlite3_column_blob(stmt, c);
          const int size = sqlite3_column_bytes(stmt, c);
          row.push_back(SqlValue::Bytes(
              data == nullptr ? std::string()
                              : std::string(static_cast<const char*>(data),
                                            static_cast<size_t>(size))));
          break;
        }
        default:
          row.push_back(SqlValue::Null());
      }
    }
    return row;
  }

  sqlite3* const db_;
  const std::string path_;
};

class SqliteBackend final : public SqlBackend {
 public:
  explicit SqliteBackend(std::string path) : path_(std::move(path)) {
    dialect_.name = "sqlite";
    dialect_.primary_key = "INTEGER PRIMARY KEY AUTOINCREMENT";
    dialect_.blob = "BLOB";
  }
  ~SqliteBackend() override { Close(); }

  const SqlDialect& dialect() const override { return dialect_; }

  absl::Status InTransaction(
      const std::function<absl::Status(SqlExecutor&)>& body) override {
    if (absl::Status status = Connect(); !status.ok()) return status;
    SqliteExecutor exec(db_, path_);
    // IMMEDIATE: the write lock up front, so that two processes on one
    // file wait on the busy timeout instead of failing at their first
    // write.
    if (absl::StatusOr<std::vector<SqlRow>> begin =
            exec.Exec("BEGIN IMMEDIATE", {});
        !begin.ok()) {
      return Drop(begin.status());
    }
    absl::Status status = body(exec);
    if (status.ok()) {
      if (absl::StatusOr<std::vector<SqlRow>> commit = exec.Exec("COMMIT", {});
          !commit.ok()) {
        status = commit.status();
      }
    }
    if (!status.ok()) {
      (void)exec.Exec("ROLLBACK", {});
      return Drop(status);
    }
    return status;
  }

 private:
  absl::Status Connect() {
    if (db_ != nullptr) return absl::OkStatus();
    std::error_code error;
    const std::filesystem::path parent =
        std::filesystem::path(path_).parent_path();
    if (!parent.empty()) std::filesystem::create_directories(parent, error);
    if (error) {
      return absl::UnavailableError(absl::StrFormat(
          "sqlite:%s: cannot create its folder: %s", path_, error.message()));
    }
    sqlite3* db = nullptr;
    const int rc = sqlite3_open_v2(
        path_.c_str(), &db,
        SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
        nullptr);
    if (rc != SQLITE_OK) {
      const std::string message =
          db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc);
      sqlite3_close(db);
      return absl::UnavailableError(
          absl::StrFormat("sqlite:%s: cannot open: %s", path_, message));
    }
    db_ = db;
    sqlite3_busy_timeout(db_, 5000);
    SqliteExecutor exec(db_, path_);
    // Reading the journal mode is the first read of the file: a file that
    // is not a database fails here.
    for (const char* pragma :
         {"PRAGMA journal_mode=WAL", "PRAGMA synchronous=NORMAL"}) {
      if (absl::StatusOr<std::vector<SqlRow>> rows = exec.Exec(pragma, {});
          !rows.ok()) {
        absl::Status status = rows.status();
        Close();
        return absl::UnavailableError(status.message());
      }
    }
    return absl::OkStatus();
  }

  // After a failure the file may be gone, replaced or unwritable: open it
  // anew next time. Statement errors keep the connection.
  absl::Status Drop(absl::Status status) {
    if (absl::IsUnavailable(status)) Close();
    return status;
  }

  void Close() {
    if (db_ != nullptr) sqlite3_close_v2(db_);
    db_ = nullptr;
  }

  const std::string path_;
  SqlDialect dialect_;
  sqlite3* db_ = nullptr;
};

}  // namespace

std::unique_ptr<SqlBackend> NewSqliteBackend(std::string path) {
  return std::make_unique<SqliteBackend>(std::move(path));
}

}  // namespace wentwrong::store

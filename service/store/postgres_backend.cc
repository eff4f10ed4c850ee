// SqlBackend on a PostgreSQL server through Debian's libpqxx (6.4).
// Parameters go as text through exec_params (NULL as a null pointer,
// bytes as bytea's hex text form); results are read by column type.
#include <pqxx/pqxx>

#include <algorithm>
#include <memory>
#include <optional>
#include <string>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "service/store/sql_backend.h"

namespace wentwrong::store {
namespace {

// pg_type oids of the columns the store reads.
constexpr pqxx::oid kBoolOid = 16;
constexpr pqxx::oid kByteaOid = 17;
constexpr pqxx::oid kInt8Oid = 20;
constexpr pqxx::oid kInt2Oid = 21;
constexpr pqxx::oid kInt4Oid = 23;
constexpr pqxx::oid kFloat4Oid = 700;
constexpr pqxx::oid kFloat8Oid = 701;

// The URI without its password, for messages.
std::string Redacted(const std::string& uri) {
  const size_t scheme = uri.find("://");
  const size_t at = uri.find('@');
  if (scheme == std::string::npos || at == std::string::npos || at < scheme) {
    return uri;
  }
  const size_t colon = uri.find(':', scheme + 3);
  if (colon == std::string::npos || colon > at) return uri;
  return uri.substr(0, colon) + ":***" + uri.substr(at);
}

class PostgresExecutor final : public SqlExecutor {
 public:
  explicit PostgresExecutor(pqxx::work* work) : work_(work) {}

  absl::StatusOr<std::vector<SqlRow>> Exec(
      std::string_view sql, const std::vector<SqlValue>& params) override {
    // Text forms first, then pointers into them (null: SQL NULL).
    std::vector<std::string> texts(params.size());
    std::vector<const char*> pointers(params.size(), nullptr);
    for (size_t i = 0; i < params.size(); ++i) {
      const auto& v = params[i].value;
      if (std::holds_alternative<std::monostate>(v)) continue;
      if (const int64_t* n = std::get_if<int64_t>(&v)) {
        texts[i] = absl::StrCat(*n);
      } else if (const double* d = std::get_if<double>(&v)) {
        texts[i] = absl::StrFormat("%.17g", *d);
      } else if (const std::string* s = std::get_if<std::string>(&v)) {
        texts[i] = *s;
      } else {
        texts[i] = absl::StrCat(
            "\\x", absl::BytesToHexString(std::get<SqlValue::Blob>(v).bytes));
      }
      pointers[i] = texts[i].c_str();
    }
    const pqxx::result result = work_->exec_params(
        std::string(sql), pqxx::prepare::make_dynamic_params(pointers));
    std::vector<SqlRow> rows;
    rows.reserve(result.size());
    for (const pqxx::row& r : result) {
      SqlRow& row = rows.emplace_back();
      row.reserve(r.size());
      for (const pqxx::field& f : r) row.push_back(Cell(f));
    }
    return rows;
  }

 private:
  static SqlValue Cell(const pqxx::field& f) {
    if (f.is_null()) return SqlValue::Null();
    switch (f.type()) {
      case kBoolOid:
        return SqlValue::Int(f.as<bool>() ? 1 : 0);
      case kInt2Oid:
      case kInt4Oid:
      case kInt8Oid:
        return SqlValue::Int(f.as<int64_t>());
      case kFloat4Oid:
      case kFloat8Oid:
        return SqlValue::Real(f.as<double>());
      case kByteaOid:
        return SqlValue::Bytes(pqxx::binarystring(f).str());
      default:
        return SqlValue::Text(std::string(f.c_str(), f.size()));
    }
  }

  pqxx::work* const work_;
};

class PostgresBackend final : public SqlBackend {
 public:
  explicit PostgresBackend(std::string uri) : uri_(std::move(uri)) {
    if (!absl::StrContains(uri_, "connect_timeout=")) {
      absl::StrAppend(&uri_, absl::StrContains(uri_, "?") ? "&" : "?",
                      "connect_timeout=5");
    }
    dialect_.name = "postgresql";
    dialect_.primary_key = "BIGSERIAL PRIMARY KEY";
    dialect_.blob = "BYTEA";
    // One migration at a time across replicas (any fixed key will do).
    dialect_.migration_lock = "SELECT pg_advisory_xact_lock(20261222)";
  }

  const SqlDialect& dialect() const override { return dialect_; }

  absl::Status InTransaction(
      const std::function<absl::Status(SqlExecutor&)>& body) override {
    try {
      if (connection_ == nullptr || !connection_->is_open()) {
        connection_ = std::make_unique<pqxx::connection>(uri_);
      }
      pqxx::work work(*connection_);
      PostgresExecutor exec(&work);
      absl::Status status = body(exec);
      if (!status.ok()) {
        work.abort();
        return status;
      }
      work.commit();
      return absl::OkStatus();
    } catch (const pqxx::broken_connection& e) {
      connection_.reset();
      return absl::UnavailableError(
          absl::StrFormat("%s: %s", Redacted(uri_), Trimmed(e.what())));
    } catch (const pqxx::in_doubt_error& e) {
      connection_.reset();
      return absl::UnavailableError(absl::StrFormat(
          "%s: commit in doubt: %s", Redacted(uri_), Trimmed(e.what())));
    } catch (const pqxx::sql_error& e) {
      // SQLSTATE classes of a server going away or out of resources (08
      // connection, 53 resources, 57 operator intervention such as a
      // shutdown, 58 system): the store is down, not the statement wrong.
      const std::string state = e.sqlstate();
      const std::string klass =
          state.substr(0, std::min<size_t>(2, state.size()));
      if (klass == "08" || klass == "53" || klass == "57" || klass == "58" ||
          connection_ == nullptr || !connection_->is_open()) {
        connection_.reset();
        return absl::UnavailableError(
            absl::StrFormat("%s: %s", Redacted(uri_), Trimmed(e.what())));
      }
      return absl::InternalError(absl::StrFormat(
          "%s: %s (in: %s)", Redacted(uri_), Trimmed(e.what()), e.query()));
    } catch (const std::exception& e) {
      // Anything else leaves the connection in an unknown state.
      connection_.reset();
      return absl::UnavailableError(
          absl::StrFormat("%s: %s", Redacted(uri_), Trimmed(e.what())));
    }
  }

 private:
  static std::string Trimmed(std::string_view what) {
    while (!what.empty() && (what.back() == '\n' || what.back() == ' ')) {
      what.remove_suffix(1);
    }
    return std::string(what);
  }

  std::string uri_;
  SqlDialect dialect_;
  std::unique_ptr<pqxx::connection> connection_;
};

}  // namespace

std::unique_ptr<SqlBackend> NewPostgresBackend(std::string uri) {
  return std::make_unique<PostgresBackend>(std::move(uri));
}

}  // namespace wentwrong::store

// EpisodeStore over a SqlBackend: the schema, its migrations, and the
// statements, shared by SQLite and PostgreSQL. An episode is one row of
// `episodes` (its listing columns and the whole EpisodeRecord as bytes);
// each feedback one row of `feedback`, the latest copied onto the episode's
// label columns in the same transaction.
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/strip.h"
#include "service/store/episode_store.h"
#include "service/store/sql_backend.h"
#include "service/store/sql_summary.h"

namespace wentwrong::store {

int64_t SqlValue::AsInt() const {
  const int64_t* n = std::get_if<int64_t>(&value);
  return n != nullptr ? *n : 0;
}

double SqlValue::AsReal() const {
  if (const double* d = std::get_if<double>(&value)) return *d;
  return static_cast<double>(AsInt());
}

const std::string& SqlValue::AsText() const {
  static const std::string* const kEmpty = new std::string();
  const std::string* s = std::get_if<std::string>(&value);
  return s != nullptr ? *s : *kEmpty;
}

const std::string& SqlValue::AsBytes() const {
  if (const Blob* b = std::get_if<Blob>(&value)) return b->bytes;
  return AsText();
}

v1::HistoryEntry SummarizeRecord(const v1::EpisodeRecord& record) {
  v1::HistoryEntry entry;
  entry.set_record_id(record.record_id());
  entry.set_episode_id(record.start().episode_id());
  entry.set_robot_id(record.start().robot_id());
  entry.set_site(record.start().site());
  entry.set_model_set(record.session().model_set().empty()
                          ? record.start().model_set()
                          : record.session().model_set());
  entry.set_model_version(record.session().model_version());
  entry.set_started_at_us(record.started_at_us());
  entry.set_ended_at_us(record.ended_at_us());
  entry.set_steps(static_cast<uint32_t>(record.steps_size()));
  if (record.steps_size() > 0) {
    entry.set_duration_seconds(
        record.steps(record.steps_size() - 1).result().t());
  }
  if (record.identifications_size() > 0) {
    const v1::Identification& last =
        record.identifications(record.identifications_size() - 1)
            .identification();
    entry.set_cause(last.cause());
    entry.set_unknown(last.unknown());
    // A truncated record lost steps; the identification still knows how
    // long the episode was.
    entry.set_steps(std::max(entry.steps(), last.steps()));
    entry.set_duration_seconds(std::max(entry.duration_seconds(), last.t()));
  }
  entry.set_ending(record.ending().kind());
  entry.set_truncated(record.truncated());
  return entry;
}

namespace {

// Debian's Abseil has a string_view of its own.
absl::string_view A(std::string_view s) { return {s.data(), s.size()}; }

// The listing's columns, in the order EntryFromRow reads them.
constexpr char kEntryColumns[] =
    "id, episode_id, robot_id, site, model_set, model_version, "
    "started_at_us, ended_at_us, steps, duration_seconds, cause, unknown, "
    "ending, truncated, label_cause, label_onset, label_note, "
    "label_principal, label_at_us, feedback_count";

v1::HistoryEntry EntryFromRow(const SqlRow& row) {
  v1::HistoryEntry e;
  e.set_record_id(row[0].AsInt());
  e.set_episode_id(row[1].AsText());
  e.set_robot_id(row[2].AsText());
  e.set_site(row[3].AsText());
  e.set_model_set(row[4].AsText());
  e.set_model_version(row[5].AsText());
  e.set_started_at_us(row[6].AsInt());
  e.set_ended_at_us(row[7].AsInt());
  e.set_steps(static_cast<uint32_t>(row[8].AsInt()));
  e.set_duration_seconds(row[9].AsReal());
  e.set_cause(row[10].AsText());
  e.set_unknown(row[11].AsInt() != 0);
  e.set_ending(static_cast<v1::RecordedEnding::Kind>(row[12].AsInt()));
  e.set_truncated(row[13].AsInt() != 0);
  if (!row[14].is_null()) {
    v1::Feedback* label = e.mutable_label();
    label->set_cause(row[14].AsText());
    if (!row[15].is_null()) label->set_onset_seconds(row[15].AsReal());
    label->set_note(row[16].AsText());
    label->set_principal(row[17].AsText());
    label->set_at_us(row[18].AsInt());
  }
  e.set_feedback_count(static_cast<uint32_t>(row[19].AsInt()));
  return e;
}

struct Migration {
  int version;
  std::vector<std::string> statements;  // ${pk} and ${blob} per dialect
};

// Every schema step, oldest first; a new one is appended, never edited.
const std::vector<Migration>& Migrations() {
  static const std::vector<Migration>* const kMigrations =
      new std::vector<Migration>{
          {1,
           {
               "CREATE TABLE episodes ("
               " id ${pk},"
               " episode_id TEXT NOT NULL,"
               " robot_id TEXT NOT NULL,"
               " site TEXT NOT NULL,"
               " model_set TEXT NOT NULL,"
               " model_version TEXT NOT NULL,"
               " principal TEXT NOT NULL,"
               " started_at_us BIGINT NOT NULL,"
               " ended_at_us BIGINT NOT NULL,"
               " steps BIGINT NOT NULL,"
               " duration_seconds DOUBLE PRECISION NOT NULL,"
               " cause TEXT NOT NULL,"
               " unknown INTEGER NOT NULL,"
               " ending INTEGER NOT NULL,"
               " truncated INTEGER NOT NULL,"
               " label_cause TEXT,"
               " label_onset DOUBLE PRECISION,"
               " label_note TEXT,"
               " label_principal TEXT,"
               " label_at_us BIGINT,"
               " feedback_count INTEGER NOT NULL DEFAULT 0,"
               " record ${blob} NOT NULL)",
               "CREATE INDEX episodes_by_episode_id ON episodes (episode_id, "
               "id)",
               "CREATE INDEX episodes_by_robot ON episodes (robot_id, id)",
               "CREATE INDEX episodes_by_start ON episodes (started_at_us)",
               "CREATE INDEX episodes_by_end ON episodes (ended_at_us)",
               "CREATE TABLE feedback ("
               " id ${pk},"
               " record_id BIGINT NOT NULL,"
               " at_us BIGINT NOT NULL,"
               " principal TEXT NOT NULL,"
               " cause TEXT NOT NULL,"
               " onset_seconds DOUBLE PRECISION,"
               " note TEXT NOT NULL)",
               "CREATE INDEX feedback_by_record ON feedback (record_id, id)",
           }},
      };
  return *kMigrations;
}

class SqlEpisodeStore final : public EpisodeStore {
 public:
  explicit SqlEpisodeStore(std::unique_ptr<SqlBackend> backend)
      : backend_(std::move(backend)) {}

  std::string_view kind() const override { return backend_->dialect().name; }

  // Creates the version table and applies the migrations past the stored
  // version, all in one transaction.
  absl::Status Migrate() {
    std::lock_guard<std::mutex> lock(mu_);
    const SqlDialect& dialect = backend_->dialect();
    return backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
      if (!dialect.migration_lock.empty()) {
        if (auto r = exec.Exec(dialect.migration_lock); !r.ok()) {
          return r.status();
        }
      }
      if (auto r = exec.Exec(
              "CREATE TABLE IF NOT EXISTS wentwrong_schema (version INTEGER "
              "NOT NULL)");
          !r.ok()) {
        return r.status();
      }
      absl::StatusOr<std::vector<SqlRow>> rows =
          exec.Exec("SELECT version FROM wentwrong_schema");
      if (!rows.ok()) return rows.status();
      int version = 0;
      if (rows->empty()) {
        if (auto r = exec.Exec("INSERT INTO wentwrong_schema VALUES (0)");
            !r.ok()) {
          return r.status();
        }
      } else {
        version = static_cast<int>((*rows)[0][0].AsInt());
      }
      if (version > kSchemaVersion) {
        return absl::FailedPreconditionError(absl::StrFormat(
            "the episode store has schema version %d, newer than this "
            "build's %d: run a newer wentwrong, or point --store elsewhere",
            version, kSchemaVersion));
      }
      for (const Migration& migration : Migrations()) {
        if (migration.version <= version) continue;
        for (const std::string& statement : migration.statements) {
          const std::string sql = absl::StrReplaceAll(
              statement,
              {{"${pk}", dialect.primary_key}, {"${blob}", dialect.blob}});
          if (auto r = exec.Exec(sql); !r.ok()) return r.status();
        }
        if (auto r = exec.Exec("UPDATE wentwrong_schema SET version = $1",
                               {SqlValue::Int(migration.version)});
            !r.ok()) {
          return r.status();
        }
      }
      return absl::OkStatus();
    });
  }

  absl::StatusOr<int64_t> Put(const v1::EpisodeRecord& record) override {
    const v1::HistoryEntry e = SummarizeRecord(record);
    std::string bytes;
    if (!record.SerializeToString(&bytes)) {
      return absl::InvalidArgumentError("the episode record cannot be encoded");
    }
    int64_t id = 0;
    std::lock_guard<std::mutex> lock(mu_);
    absl::Status status =
        backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
          absl::StatusOr<std::vector<SqlRow>> rows = exec.Exec(
              "INSERT INTO episodes (episode_id, robot_id, site, model_set, "
              "model_version, principal, started_at_us, ended_at_us, steps, "
              "duration_seconds, cause, unknown, ending, truncated, record) "
              "VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, "
              "$13, $14, $15) RETURNING id",
              {SqlValue::Text(e.episode_id()), SqlValue::Text(e.robot_id()),
               SqlValue::Text(e.site()), SqlValue::Text(e.model_set()),
               SqlValue::Text(e.model_version()),
               SqlValue::Text(record.principal()),
               SqlValue::Int(e.started_at_us()), SqlValue::Int(e.ended_at_us()),
               SqlValue::Int(e.steps()), SqlValue::Real(e.duration_seconds()),
               SqlValue::Text(e.cause()), SqlValue::Int(e.unknown() ? 1 : 0),
               SqlValue::Int(e.ending()), SqlValue::Int(e.truncated() ? 1 : 0),
               SqlValue::Bytes(std::move(bytes))});
          if (!rows.ok()) return rows.status();
          if (rows->empty()) return absl::InternalError("INSERT gave no id");
          id = (*rows)[0][0].AsInt();
          return absl::OkStatus();
        });
    if (!status.ok()) return status;
    return id;
  }

  absl::StatusOr<StoredEpisode> Get(std::string_view id) override {
    int64_t record_id = 0;
    absl::string_view rest = A(id);
    const bool by_record = absl::ConsumePrefix(&rest, "#");
    if (by_record && !absl::SimpleAtoi(rest, &record_id)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("id \"#%s\": a record id is # and a number", id));
    }
    StoredEpisode out;
    std::lock_guard<std::mutex> lock(mu_);
    absl::Status status =
        backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
          absl::StatusOr<std::vector<SqlRow>> rows =
              by_record
                  ? exec.Exec(absl::StrCat("SELECT ", kEntryColumns,
                                           ", record FROM episodes WHERE id = "
                                           "$1"),
                              {SqlValue::Int(record_id)})
                  : exec.Exec(absl::StrCat("SELECT ", kEntryColumns,
                                           ", record FROM episodes WHERE "
                                           "episode_id = $1 ORDER BY id DESC "
                                           "LIMIT 1"),
                              {SqlValue::Text(std::string(id))});
          if (!rows.ok()) return rows.status();
          if (rows->empty()) {
            return absl::NotFoundError(absl::StrFormat(
                "no recorded episode %s%s", by_record ? "#" : "", id));
          }
          const SqlRow& row = (*rows)[0];
          out.entry = EntryFromRow(row);
          if (!out.record.ParseFromString(row.back().AsBytes())) {
            return absl::DataLossError(absl::StrFormat(
                "recorded episode #%d does not decode", out.entry.record_id()));
          }
          out.record.set_record_id(out.entry.record_id());
          absl::StatusOr<std::vector<SqlRow>> feedback = exec.Exec(
              "SELECT cause, onset_seconds, note, principal, at_us FROM "
              "feedback WHERE record_id = $1 ORDER BY id",
              {SqlValue::Int(out.entry.record_id())});
          if (!feedback.ok()) return feedback.status();
          for (const SqlRow& f : *feedback) {
            v1::Feedback& item = out.feedback.emplace_back();
            item.set_cause(f[0].AsText());
            if (!f[1].is_null()) item.set_onset_seconds(f[1].AsReal());
            item.set_note(f[2].AsText());
            item.set_principal(f[3].AsText());
            item.set_at_us(f[4].AsInt());
          }
          return absl::OkStatus();
        });
    if (!status.ok()) return status;
    return out;
  }

  absl::StatusOr<HistoryPage> List(const HistoryQuery& q) override {
    if (q.page_size < 1 || q.page_size > kMaxPageSize) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "page_size %d: want 1..%d", q.page_size, kMaxPageSize));
    }
    std::string where = "1 = 1";
    std::vector<SqlValue> params;
    const auto add = [&](std::string_view condition, SqlValue value) {
      params.push_back(std::move(value));
      absl::StrAppend(
          &where, " AND ",
          absl::StrReplaceAll(A(condition),
                              {{"$?", absl::StrCat("$", params.size())}}));
    };
    if (!q.robot_id.empty()) add("robot_id = $?", SqlValue::Text(q.robot_id));
    if (!q.site.empty()) add("site = $?", SqlValue::Text(q.site));
    if (!q.cause.empty()) {
      add("COALESCE(label_cause, cause) = $?", SqlValue::Text(q.cause));
    }
    if (q.since_us != 0) add("started_at_us >= $?", SqlValue::Int(q.since_us));
    if (q.until_us != 0) add("started_at_us < $?", SqlValue::Int(q.until_us));
    if (q.labelled.has_value()) {
      absl::StrAppend(&where, *q.labelled ? " AND label_cause IS NOT NULL"
                                          : " AND label_cause IS NULL");
    }
    if (q.before_record_id != 0) {
      add("id < $?", SqlValue::Int(q.before_record_id));
    }
    // One more than a page says whether there is a next one.
    const std::string sql =
        absl::StrCat("SELECT ", kEntryColumns, " FROM episodes WHERE ", where,
                     " ORDER BY id DESC LIMIT ", q.page_size + 1);
    HistoryPage page;
    std::lock_guard<std::mutex> lock(mu_);
    absl::Status status =
        backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
          absl::StatusOr<std::vector<SqlRow>> rows = exec.Exec(sql, params);
          if (!rows.ok()) return rows.status();
          for (const SqlRow& row : *rows) {
            if (page.entries.size() == q.page_size) {
              page.next_before_record_id = page.entries.back().record_id();
              break;
            }
            page.entries.push_back(EntryFromRow(row));
          }
          return absl::OkStatus();
        });
    if (!status.ok()) return status;
    return page;
  }

  absl::Status AddFeedback(int64_t record_id, const v1::Feedback& f) override {
    const SqlValue onset = f.has_onset_seconds()
                               ? SqlValue::Real(f.onset_seconds())
                               : SqlValue::Null();
    std::lock_guard<std::mutex> lock(mu_);
    return backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
      absl::StatusOr<std::vector<SqlRow>> updated = exec.Exec(
          "UPDATE episodes SET label_cause = $2, label_onset = $3, "
          "label_note = $4, label_principal = $5, label_at_us = $6, "
          "feedback_count = feedback_count + 1 WHERE id = $1 RETURNING id",
          {SqlValue::Int(record_id), SqlValue::Text(f.cause()), onset,
           SqlValue::Text(f.note()), SqlValue::Text(f.principal()),
           SqlValue::Int(f.at_us())});
      if (!updated.ok()) return updated.status();
      if (updated->empty()) {
        return absl::NotFoundError(
            absl::StrFormat("no recorded episode #%d", record_id));
      }
      absl::StatusOr<std::vector<SqlRow>> inserted = exec.Exec(
          "INSERT INTO feedback (record_id, at_us, principal, cause, "
          "onset_seconds, note) VALUES ($1, $2, $3, $4, $5, $6)",
          {SqlValue::Int(record_id), SqlValue::Int(f.at_us()),
           SqlValue::Text(f.principal()), SqlValue::Text(f.cause()), onset,
           SqlValue::Text(f.note())});
      return inserted.status();
    });
  }

  absl::StatusOr<v1::HistorySummaryResponse> Summarize(
      const SummaryQuery& query) override {
    if (absl::Status valid = CheckSummaryQuery(query); !valid.ok()) {
      return valid;
    }
    absl::StatusOr<v1::HistorySummaryResponse> summary;
    std::lock_guard<std::mutex> lock(mu_);
    absl::Status status =
        backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
          summary = RunSummary(exec, query);
          return summary.status();
        });
    if (!status.ok()) return status;
    return summary;
  }

  absl::StatusOr<int64_t> DeleteEndedBefore(int64_t cutoff_us) override {
    int64_t deleted = 0;
    std::lock_guard<std::mutex> lock(mu_);
    absl::Status status =
        backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
          if (auto r = exec.Exec(
                  "DELETE FROM feedback WHERE record_id IN (SELECT id FROM "
                  "episodes WHERE ended_at_us < $1)",
                  {SqlValue::Int(cutoff_us)});
              !r.ok()) {
            return r.status();
          }
          absl::StatusOr<std::vector<SqlRow>> rows = exec.Exec(
              "DELETE FROM episodes WHERE ended_at_us < $1 RETURNING id",
              {SqlValue::Int(cutoff_us)});
          if (!rows.ok()) return rows.status();
          deleted = static_cast<int64_t>(rows->size());
          return absl::OkStatus();
        });
    if (!status.ok()) return status;
    return deleted;
  }

  absl::StatusOr<int> SchemaVersion() override {
    int version = 0;
    std::lock_guard<std::mutex> lock(mu_);
    absl::Status status =
        backend_->InTransaction([&](SqlExecutor& exec) -> absl::Status {
          absl::StatusOr<std::vector<SqlRow>> rows =
              exec.Exec("SELECT version FROM wentwrong_schema");
          if (!rows.ok()) return rows.status();
          if (rows->empty()) return absl::NotFoundError("no schema version");
          version = static_cast<int>((*rows)[0][0].AsInt());
          return absl::OkStatus();
        });
    if (!status.ok()) return status;
    return version;
  }

 private:
  std::mutex mu_;
  const std::unique_ptr<SqlBackend> backend_ ABSL_PT_GUARDED_BY(mu_);
};

}  // namespace

absl::Status CheckStoreUrl(std::string_view url_view) {
  const absl::string_view url = A(url_view);
  if (absl::StartsWith(url, "sqlite:")) {
    if (url.size() == std::string_view("sqlite:").size()) {
      return absl::InvalidArgumentError(
          "store URL \"sqlite:\" names no file (want sqlite:PATH)");
    }
    return absl::OkStatus();
  }
  if (absl::StartsWith(url, "postgresql://") ||
      absl::StartsWith(url, "postgres://")) {
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "store URL \"%s\": want sqlite:PATH or postgresql://...", url));
}

absl::StatusOr<std::unique_ptr<EpisodeStore>> OpenEpisodeStore(
    std::string_view url_view) {
  if (absl::Status status = CheckStoreUrl(url_view); !status.ok()) {
    return status;
  }
  absl::string_view url = A(url_view);
  std::unique_ptr<SqlBackend> backend =
      absl::ConsumePrefix(&url, "sqlite:")
          ? NewSqliteBackend(std::string(url))
          : NewPostgresBackend(std::string(url));
  auto store = std::make_unique<SqlEpisodeStore>(std::move(backend));
  if (absl::Status status = store->Migrate(); !status.ok()) return status;
  return store;
}

}  // namespace wentwrong::store

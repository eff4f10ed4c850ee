#include "service/security/token_store.h"

#include <openssl/evp.h>
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <iostream>
#include <sstream>
#include <unordered_set>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace wentwrong::service::security {
namespace {

// Shorter tokens are refused: a bearer token is a password that a client
// sends on every call, and a short one can be guessed.
constexpr size_t kMinTokenLength = 16;

// A field of a bad line, quoted, for an error: a field as long as a token
// could be one in the wrong column, so it is described, not shown.
std::string Shown(absl::string_view field) {
  if (field.size() < kMinTokenLength) return absl::StrCat("\"", field, "\"");
  return absl::StrFormat("of %d characters (not shown: it could be a token)",
                         field.size());
}

bool ValidName(absl::string_view name) {
  if (name.empty() || name.size() > 64) return false;
  for (const char c : name) {
    if (!absl::ascii_isalnum(static_cast<unsigned char>(c)) && c != '-' &&
        c != '_' && c != '.') {
      return false;
    }
  }
  return true;
}

absl::StatusOr<uint32_t> ParseScopes(absl::string_view text) {
  if (text == "*") return kAllScopes;
  uint32_t scopes = 0;
  for (absl::string_view part : absl::StrSplit(text, ',')) {
    if (part == "stream") {
      scopes |= static_cast<uint32_t>(Scope::kStream);
    } else if (part == "read") {
      scopes |= static_cast<uint32_t>(Scope::kRead);
    } else if (part == "metrics") {
      scopes |= static_cast<uint32_t>(Scope::kMetrics);
    } else if (part == "label") {
      scopes |= static_cast<uint32_t>(Scope::kLabel);
    } else {
      return absl::InvalidArgumentError(absl::StrFormat(
          "unknown scope %s (want a comma list of stream, read, metrics, "
          "label, or *)",
          Shown(part)));
    }
  }
  return scopes;
}

absl::Status ParseLimit(absl::string_view field, TokenLimits* limits,
                        std::unordered_set<std::string>* seen) {
  const size_t eq = field.find('=');
  if (eq == absl::string_view::npos) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "field %s: want key=value (max_streams, max_messages_per_second, "
        "max_message_bytes)",
        Shown(field)));
  }
  const std::string key(field.substr(0, eq));
  const absl::string_view value = field.substr(eq + 1);
  if (!seen->insert(key).second) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s is given twice", key));
  }
  if (key == "max_streams" || key == "max_message_bytes") {
    uint32_t n = 0;
    if (!absl::SimpleAtoi(value, &n) || n == 0) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s=%s: want a whole number from 1 to %d", key,
                          Shown(value), UINT32_MAX));
    }
    (key == "max_streams" ? limits->max_streams : limits->max_message_bytes) =
        n;
    return absl::OkStatus();
  }
  if (key == "max_messages_per_second") {
    double rate = 0;
    if (!absl::SimpleAtod(value, &rate) || !std::isfinite(rate) || rate <= 0) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s=%s: want a number of messages per second above 0",
                          key, Shown(value)));
    }
    limits->max_messages_per_second = rate;
    return absl::OkStatus();
  }
  return absl::InvalidArgumentError(absl::StrFormat(
      "unknown field %s (want max_streams, max_messages_per_second or "
      "max_message_bytes)",
      Shown(key)));
}

// `header` without the "Bearer " scheme (case-insensitive, RFC 6750), or
// nullopt when it is not a bearer credential.
std::optional<absl::string_view> BearerToken(absl::string_view header) {
  header = absl::StripAsciiWhitespace(header);
  constexpr absl::string_view kScheme = "bearer";
  if (header.size() <= kScheme.size() ||
      !absl::EqualsIgnoreCase(header.substr(0, kScheme.size()), kScheme) ||
      !absl::ascii_isspace(
          static_cast<unsigned char>(header[kScheme.size()]))) {
    return std::nullopt;
  }
  absl::string_view token =
      absl::StripLeadingAsciiWhitespace(header.substr(kScheme.size()));
  if (token.empty()) return std::nullopt;
  return token;
}

}  // namespace

const char* ScopeName(Scope scope) {
  switch (scope) {
    case Scope::kStream:
      return "stream";
    case Scope::kRead:
      return "read";
    case Scope::kMetrics:
      return "metrics";
    case Scope::kLabel:
      return "label";
  }
  return "unknown";
}

std::string TokenDigest(std::string_view token) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  if (EVP_Digest(token.data(), token.size(), digest, &length, EVP_sha256(),
                 nullptr) != 1) {
    // Not expected with OpenSSL's built-in SHA-256; an empty digest
    // matches no token.
    return "";
  }
  return std::string(reinterpret_cast<const char*>(digest), length);
}

absl::StatusOr<TokenTable> ParseTokens(std::string_view std_text,
                                       const std::string& file) {
  const absl::string_view text(std_text.data(), std_text.size());
  TokenTable table;
  std::unordered_map<std::string, int> names;  // name -> its line
  int number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++number;
    const auto fail = [&](const std::string& problem) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s:%d: %s", file, number, problem));
    };
    if (const size_t hash = line.find('#'); hash != absl::string_view::npos) {
      line = line.substr(0, hash);
    }
    std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t\r"), absl::SkipEmpty());
    if (fields.empty()) continue;
    if (fields.size() < 3) {
      return fail(
          "want <name> <token> <scopes> [max_streams=N] "
          "[max_messages_per_second=R] [max_message_bytes=B]");
    }
    Principal principal;
    principal.name = std::string(fields[0]);
    if (!ValidName(principal.name)) {
      return fail(absl::StrFormat(
          "name %s: want 1 to 64 letters, digits, '-', '_' or '.'",
          Shown(principal.name)));
    }
    if (auto [it, added] = names.emplace(principal.name, number); !added) {
      return fail(absl::StrFormat("name \"%s\" is already on line %d",
                                  principal.name, it->second));
    }
    const absl::string_view token = fields[1];
    if (token.size() < kMinTokenLength) {
      return fail(absl::StrFormat(
          "the token of \"%s\" has %d characters: want at least %d",
          principal.name, token.size(), kMinTokenLength));
    }
    absl::StatusOr<uint32_t> scopes = ParseScopes(fields[2]);
    if (!scopes.ok()) return fail(std::string(scopes.status().message()));
    principal.scopes = *scopes;
    std::unordered_set<std::string> seen;
    for (size_t i = 3; i < fields.size(); ++i) {
      if (absl::Status s = ParseLimit(fields[i], &principal.limits, &seen);
          !s.ok()) {
        return fail(std::string(s.message()));
      }
    }
    std::string digest =
        TokenDigest(std::string_view(token.data(), token.size()));
    const std::string name = principal.name;
    if (auto [it, added] =
            table.by_digest.emplace(std::move(digest), std::move(principal));
        !added) {
      return fail(
          absl::StrFormat("the token of \"%s\" is also the token of "
                          "\"%s\" (tokens must differ)",
                          name, it->second.name));
    }
  }
  return table;
}

absl::StatusOr<TokenTable> ReadTokensFile(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return absl::NotFoundError(
        absl::StrFormat("%s: cannot read the tokens file", path.string()));
  }
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) {
    return absl::DataLossError(
        absl::StrFormat("%s: error reading the tokens file", path.string()));
  }
  return ParseTokens(text.str(), path.string());
}

TokenStore::TokenStore(TokenStoreOptions options)
    : options_(std::move(options)) {}

absl::StatusOr<std::unique_ptr<TokenStore>> TokenStore::Open(
    TokenStoreOptions options) {
  std::unique_ptr<TokenStore> store(new TokenStore(std::move(options)));
  if (!store->enabled()) return store;
  std::lock_guard<std::mutex> reload(store->reload_mu_);
  store->stamp_ = Stamp(store->options_.path);
  absl::StatusOr<TokenTable> table = ReadTokensFile(store->options_.path);
  if (!table.ok()) return table.status();
  {
    std::lock_guard<std::mutex> lock(store->mu_);
    store->table_ = std::make_shared<const TokenTable>(*std::move(table));
  }
  if (store->options_.reload_every_s > 0) {
    TokenStore* const raw = store.get();
    store->poller_ = std::thread([raw] { raw->PollLoop(); });
  }
  return store;
}

TokenStore::~TokenStore() {
  {
    std::lock_guard<std::mutex> lock(stop_mu_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (poller_.joinable()) poller_.join();
}

absl::StatusOr<Principal> TokenStore::Authorize(
    std::optional<std::string_view> authorization, Scope scope) const {
  if (!enabled()) return Principal{"anonymous", kAllScopes, {}};
  std::optional<absl::string_view> token;
  if (authorization.has_value()) {
    token = BearerToken(
        absl::string_view(authorization->data(), authorization->size()));
  }
  if (!token.has_value()) {
    return absl::UnauthenticatedError("missing bearer token");
  }
  const std::string digest =
      TokenDigest(std::string_view(token->data(), token->size()));
  std::shared_ptr<const TokenTable> table;
  {
    std::lock_guard<std::mutex> lock(mu_);
    table = table_;
  }
  const auto it = table->by_digest.find(digest);
  if (it == table->by_digest.end()) {
    return absl::UnauthenticatedError("unknown token");
  }
  if (!it->second.Allows(scope)) {
    return absl::PermissionDeniedError(absl::StrFormat(
        "token '%s' lacks scope '%s'", it->second.name, ScopeName(scope)));
  }
  return it->second;
}

size_t TokenStore::size() const {
  std::lock_guard<std::mutex> lock(mu_);
  return table_ == nullptr ? 0 : table_->by_digest.size();
}

TokenStore::FileStamp TokenStore::Stamp(const std::filesystem::path& path) {
  struct stat st {};
  FileStamp stamp;
  if (stat(path.c_str(), &st) != 0) return stamp;
  stamp.exists = true;
  stamp.mtime_ns = static_cast<int64_t>(st.st_mtim.tv_sec) * 1'000'000'000 +
                   st.st_mtim.tv_nsec;
  stamp.size = st.st_size;
  stamp.inode = st.st_ino;
  return stamp;
}

absl::Status TokenStore::ReloadIfChanged() {
  if (!enabled()) return absl::OkStatus();
  std::lock_guard<std::mutex> reload(reload_mu_);
  const FileStamp now = Stamp(options_.path);
  if (now == stamp_) return absl::OkStatus();
  stamp_ = now;  // a bad file is reported once, not at every poll
  absl::StatusOr<TokenTable> table = ReadTokensFile(options_.path);
  if (!table.ok()) {
    Log(
        absl::StrFormat("tokens file changed but cannot be used, keeping the "
                        "%d tokens served: %s",
                        size(), table.status().message()));
    if (options_.on_reload) options_.on_reload(false);
    return table.status();
  }
  const size_t count = table->by_digest.size();
  {
    std::lock_guard<std::mutex> lock(mu_);
    table_ = std::make_shared<const TokenTable>(*std::move(table));
  }
  Log(absl::StrFormat("tokens reloaded from %s: %d tokens",
                      options_.path.string(), count));
  if (options_.on_reload) options_.on_reload(true);
  return absl::OkStatus();
}

void TokenStore::PollLoop() {
  const auto period = std::chrono::duration<double>(options_.reload_every_s);
  std::unique_lock<std::mutex> lock(stop_mu_);
  while (!stop_cv_.wait_for(
      lock, period,
      [this]() ABSL_EXCLUSIVE_LOCKS_REQUIRED(stop_mu_) { return stop_; })) {
    lock.unlock();
    (void)ReloadIfChanged();
    lock.lock();
  }
}

void TokenStore::Log(const std::string& line) const {
  if (options_.log) {
    options_.log(line);
  } else {
    std::cerr << "wentwrongd: " << line << std::endl;
  }
}

}  // namespace wentwrong::service::security

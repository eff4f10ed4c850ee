// Bearer tokens: the tokens file, its reloads, and the check of a
// request's `authorization: Bearer <token>` against a scope.
//
// The tokens file (--tokens-file; docs/security.md) has one token a line,
// `#` starting a comment, blank lines ignored:
//
//   <name> <token> <scopes> [max_streams=N] [max_messages_per_second=R]
//       [max_message_bytes=B]
//
// <scopes> is a comma list of stream, read, metrics and label, or `*` for
// all.
// Names and tokens are unique in a file. Tokens are kept only as their
// SHA-256 digests, looked up in a hash map; a name is what logs and errors
// show, never the token.
#pragma once

#include <sys/types.h>

#include <condition_variable>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <thread>
#include <unordered_map>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "service/security/principal.h"

namespace wentwrong::service::security {

// Every scope bit.
inline constexpr uint32_t kAllScopes = static_cast<uint32_t>(Scope::kStream) |
                                       static_cast<uint32_t>(Scope::kRead) |
                                       static_cast<uint32_t>(Scope::kMetrics) |
                                       static_cast<uint32_t>(Scope::kLabel);

// "stream", "read", "metrics", "label".
const char* ScopeName(Scope scope);

// The tokens of one file: SHA-256 digest of the token -> its principal.
struct TokenTable {
  std::unordered_map<std::string, Principal> by_digest;
};

// Parses the text of a tokens file; `file` names it in errors, which read
// "<file>:<line>: <problem>" (an unknown scope, a bad or unknown key=value
// field, a missing field, a duplicate name or token). Never puts a token
// in an error.
[[nodiscard]] absl::StatusOr<TokenTable> ParseTokens(std::string_view text,
                                                     const std::string& file);

// Reads and parses `path`; NotFound / InvalidArgument naming it.
[[nodiscard]] absl::StatusOr<TokenTable> ReadTokensFile(
    const std::filesystem::path& path);

// The SHA-256 digest of `token` (32 raw bytes).
std::string TokenDigest(std::string_view token);

struct TokenStoreOptions {
  // The tokens file; empty: no tokens are checked and every caller is
  // Principal{"anonymous", every scope}.
  std::filesystem::path path;
  // How often the file is looked at for a change of its modification
  // time, size or inode (seconds; <= 0: never, the tokens read at Open
  // stay). Default 5.
  double reload_every_s = 5;
  // Called after each reload attempt of a changed file (true: the new
  // tokens serve; false: the file was bad and the old tokens stay). May be
  // empty. Runs on the store's polling thread.
  std::function<void(bool ok)> on_reload;
  // Where reload outcomes are logged (one line each, no token); empty:
  // std::cerr with a "wentwrongd: " prefix.
  std::function<void(const std::string&)> log;
};

// The tokens a server checks. Thread-safe; Authorize is cheap (a SHA-256
// of the token, a hash lookup and a shared_ptr copy under a mutex).
class TokenStore {
 public:
  // Reads the file (if any) and starts the polling thread (if
  // options.reload_every_s > 0). InvalidArgument / NotFound naming the
  // file and line when it cannot be used.
  [[nodiscard]] static absl::StatusOr<std::unique_ptr<TokenStore>> Open(
      TokenStoreOptions options);
  TokenStore(const TokenStore&) = delete;
  TokenStore& operator=(const TokenStore&) = delete;
  ~TokenStore();  // stops the polling thread

  // Whether tokens are checked (a tokens file was given).
  bool enabled() const { return !options_.path.empty(); }

  // The principal of a request whose `authorization` header (or gRPC
  // metadata) is `authorization` (nullopt: none sent), if it may use
  // `scope`: Unauthenticated "missing bearer token" (no header, or not
  // "Bearer <token>") or "unknown token", PermissionDenied "token 'NAME'
  // lacks scope 'stream'". Without tokens: the anonymous principal.
  [[nodiscard]] absl::StatusOr<Principal> Authorize(
      std::optional<std::string_view> authorization, Scope scope) const;

  // Looks at the file now and reloads it when it changed (what the
  // polling thread does every reload_every_s). Returns OK when nothing
  // changed or the new tokens serve, else the file's error (the old tokens
  // stay).
  absl::Status ReloadIfChanged();

  // Tokens currently served.
  size_t size() const;

 private:
  struct FileStamp {
    bool exists = false;
    int64_t mtime_ns = 0;
    off_t size = 0;
    ino_t inode = 0;
    bool operator==(const FileStamp& other) const {
      return exists == other.exists && mtime_ns == other.mtime_ns &&
             size == other.size && inode == other.inode;
    }
  };
  explicit TokenStore(TokenStoreOptions options);
  static FileStamp Stamp(const std::filesystem::path& path);
  void PollLoop();
  void Log(const std::string& line) const;

  const TokenStoreOptions options_;
  mutable std::mutex mu_;
  std::shared_ptr<const TokenTable> table_ ABSL_GUARDED_BY(mu_);
  std::mutex reload_mu_;  // one reload at a time
  FileStamp stamp_ ABSL_GUARDED_BY(reload_mu_);
  std::mutex stop_mu_;
  std::condition_variable stop_cv_;
  bool stop_ ABSL_GUARDED_BY(stop_mu_) = false;
  std::thread poller_;
};

}  // namespace wentwrong::service::security

// The server's credential check: the tokens (TokenStore) and the counts of
// refusals and reloads, shared by the gRPC service and the HTTP servers.
#pragma once

#include <memory>
#include <optional>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "prometheus/counter.h"
#include "prometheus/registry.h"
#include "service/security/principal.h"
#include "service/security/token_store.h"

namespace wentwrong::service::security {

enum class Transport { kGrpc, kHttp };

// Metrics (on the server's registry):
//   wentwrong_auth_refusals_total{transport="grpc"|"http",
//       code="UNAUTHENTICATED"|"PERMISSION_DENIED"}
//   wentwrong_tokens_reloads_total{outcome="ok"|"error"}
class Gate {
 public:
  // The series are registered on `registry`, which must outlive the gate.
  // Until Open, no tokens are checked.
  explicit Gate(prometheus::Registry& registry);
  Gate(const Gate&) = delete;
  Gate& operator=(const Gate&) = delete;

  // Opens the tokens (options.path empty: none are checked); must be
  // called before any request is checked, and at most once. The store's
  // reload outcomes are counted. The TokenStore's errors.
  [[nodiscard]] absl::Status Open(TokenStoreOptions options);

  // The principal of a request (TokenStore::Authorize); a refusal is
  // counted by transport and code.
  [[nodiscard]] absl::StatusOr<Principal> Check(
      Transport transport, std::optional<std::string_view> authorization,
      Scope scope) const;

  // Whether a tokens file is checked.
  bool tokens_enabled() const { return store_->enabled(); }
  TokenStore& store() { return *store_; }

 private:
  std::unique_ptr<TokenStore> store_;
  // [transport][0: UNAUTHENTICATED, 1: PERMISSION_DENIED]
  prometheus::Counter* refusals_[2][2] = {};
  prometheus::Counter* reloads_ok_ = nullptr;
  prometheus::Counter* reloads_error_ = nullptr;
};

}  // namespace wentwrong::service::security

#include "service/security/gate.h"

#include <utility>

#include "prometheus/family.h"

namespace wentwrong::service::security {

Gate::Gate(prometheus::Registry& registry) {
  prometheus::Family<prometheus::Counter>& refusals =
      prometheus::BuildCounter()
          .Name("wentwrong_auth_refusals_total")
          .Help(
              "Calls refused for their credential (no or an unknown "
              "bearer token: UNAUTHENTICATED; a token without the scope: "
              "PERMISSION_DENIED), by transport and code.")
          .Register(registry);
  const char* const transports[2] = {"grpc", "http"};
  const char* const codes[2] = {"UNAUTHENTICATED", "PERMISSION_DENIED"};
  for (int t = 0; t < 2; ++t) {
    for (int c = 0; c < 2; ++c) {
      refusals_[t][c] =
          &refusals.Add({{"transport", transports[t]}, {"code", codes[c]}});
    }
  }
  prometheus::Family<prometheus::Counter>& reloads =
      prometheus::BuildCounter()
          .Name("wentwrong_tokens_reloads_total")
          .Help(
              "Reloads of the changed tokens file by outcome (error: the "
              "new file was refused and the old tokens kept serving).")
          .Register(registry);
  reloads_ok_ = &reloads.Add({{"outcome", "ok"}});
  reloads_error_ = &reloads.Add({{"outcome", "error"}});
  // No tokens until Open.
  store_ = *TokenStore::Open(TokenStoreOptions{});
}

absl::Status Gate::Open(TokenStoreOptions options) {
  prometheus::Counter* const ok = reloads_ok_;
  prometheus::Counter* const error = reloads_error_;
  std::function<void(bool)> then = std::move(options.on_reload);
  options.on_reload = [ok, error, then](bool success) {
    (success ? ok : error)->Increment();
    if (then) then(success);
  };
  absl::StatusOr<std::unique_ptr<TokenStore>> store =
      TokenStore::Open(std::move(options));
  if (!store.ok()) return store.status();
  store_ = *std::move(store);
  return absl::OkStatus();
}

absl::StatusOr<Principal> Gate::Check(
    Transport transport, std::optional<std::string_view> authorization,
    Scope scope) const {
  absl::StatusOr<Principal> principal = store_->Authorize(authorization, scope);
  if (!principal.ok()) {
    const int t = transport == Transport::kGrpc ? 0 : 1;
    const int c = absl::IsPermissionDenied(principal.status()) ? 1 : 0;
    refusals_[t][c]->Increment();
  }
  return principal;
}

}  // namespace wentwrong::service::security

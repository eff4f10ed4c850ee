// Who a request comes from, once its credential was checked
// (service/security/token_store.h), and what it may do.
#pragma once

#include <cstdint>
#include <string>

namespace wentwrong::service::security {

// What a token allows; a tokens file line lists them by name.
enum class Scope : uint32_t {
  kStream = 1u << 0,   // "stream": StreamEpisode, Identify (gRPC, HTTP)
  kRead = 1u << 1,     // "read": ListModels, /v1/models, the dashboard,
                       // /v1/episodes..., /v1/identifications, the
                       // history (ListHistory, GetHistory, /v1/history...)
  kMetrics = 1u << 2,  // "metrics": /metrics
  kLabel = 1u << 3,    // "label": Feedback, POST /v1/history/{id}/feedback
};

// Per-token overrides of the server's per-token limits (0: the flag's
// value applies).
struct TokenLimits {
  uint32_t max_streams = 0;
  double max_messages_per_second = 0;
  uint32_t max_message_bytes = 0;
};

struct Principal {
  // The token's name in the tokens file (never the secret itself): what
  // logs, errors and per-token limits use. "anonymous" when the server
  // checks no tokens.
  std::string name;
  uint32_t scopes = 0;  // Scope bits
  TokenLimits limits;

  bool Allows(Scope scope) const {
    return (scopes & static_cast<uint32_t>(scope)) != 0;
  }
};

}  // namespace wentwrong::service::security

// Limits against abuse, per connection and per token: concurrent streams,
// messages per second and bytes per message. No gRPC here: the stream
// reactor, the gRPC Identify and POST /v1/identify key it by their own
// connection strings (the gRPC peer, "ipv4:127.0.0.1:5123"; the HTTP
// remote "127.0.0.1:5123") and by the Principal's name.
//
// Messages per second are a token bucket per connection and per token
// (GCRA: one atomic "time the bucket is full again" per bucket): it holds
// rate x --message-burst-seconds messages and refills at the rate, so a
// client may send a burst (a resumed stream resending its episode
// unpaced) as long as its average stays under the rate.
//
// Memory: one entry per connection and per token that has a limit set.
// An entry goes away once no stream holds it and its bucket is full again,
// which is at most --message-burst-seconds after its last message (an
// entry without a rate limit goes with its last stream); a sweep each
// second, run by the next call, removes them. So the entries are at most
// the keys with a stream open plus those that sent a message within the
// last --message-burst-seconds (plus one second).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>
#include <string_view>
#include <unordered_map>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "service/security/principal.h"

namespace wentwrong::service::security {

// The flags of the limits; 0 for a limit: none. Per-token overrides
// (Principal::limits, from the tokens file) win over the per-token flags.
struct LimitsOptions {
  // Most streams open at once on one connection
  // (--max-streams-per-connection). Behind a load balancer the connection
  // is the balancer's, carrying many robots: hence no limit by default
  // (--max-sessions bounds the server as a whole).
  uint32_t max_streams_per_connection = 0;
  // Most streams open at once with one token (--max-streams-per-token);
  // without tokens every client is "anonymous", so this bounds them all.
  uint32_t max_streams_per_token = 0;
  // Messages (stream requests, Identify calls) per second on one connection
  // (--max-messages-per-second-per-connection) and with one token
  // (--max-messages-per-second-per-token). A robot sends 10 (fused) to
  // about 117 (raw samples one per request) a second; a token may stand
  // for a whole fleet: no limit by default.
  double max_messages_per_second_per_connection = 0;
  double max_messages_per_second_per_token = 0;
  // A bucket holds rate x this many messages (at least one)
  // (--message-burst-seconds): long enough that a stream resumed after a
  // break may resend its episode so far at once (an episode is well under
  // a minute at the robot's own rate).
  double message_burst_seconds = 60;
};

// What refused: the label of wentwrong_limit_refusals_total{limit}.
enum class Limit {
  kStreamsPerConnection,
  kStreamsPerToken,
  kMessagesPerSecondPerConnection,
  kMessagesPerSecondPerToken,
  kMessageBytesPerToken,
};
inline constexpr int kNumLimits = 5;

// "streams_per_connection", "streams_per_token",
// "messages_per_second_per_connection", "messages_per_second_per_token",
// "message_bytes_per_token".
const char* LimitName(Limit limit);

// Thread-safe. Leases must not outlive the Limits they came from.
class Limits {
 public:
  // Steady-clock nanoseconds; the default reads std::chrono::steady_clock.
  using Clock = std::function<int64_t()>;
  // Told of each refusal (on the refusing thread); may be empty.
  using OnRefusal = std::function<void(Limit)>;

  explicit Limits(LimitsOptions options, OnRefusal on_refusal = nullptr,
                  Clock clock = nullptr);
  Limits(const Limits&) = delete;
  Limits& operator=(const Limits&) = delete;
  // Every lease must have been released before.
  ~Limits();

  struct Entry;

  // One open stream's place under the stream limits of its connection and
  // its token, and its way to charge messages. Releases the place when
  // destroyed (or Release). An empty (default) lease limits nothing.
  class Lease {
   public:
    Lease() = default;
    Lease(Lease&& other) noexcept;
    Lease& operator=(Lease&& other) noexcept;
    Lease(const Lease&) = delete;
    Lease& operator=(const Lease&) = delete;
    ~Lease() { Release(); }
    void Release();

    // Whether Charge looks at the message's size (the token has a
    // max_message_bytes of its own): callers compute it only then.
    bool checks_bytes() const { return max_message_bytes_ != 0; }
    // One message of `bytes` bytes (looked at only when checks_bytes()):
    // OK, or ResourceExhausted naming the limit (the token's bytes per
    // message, then the connection's rate, then the token's). A refused
    // message takes nothing from either bucket.
    [[nodiscard]] absl::Status Charge(size_t bytes = 0);

   private:
    friend class Limits;
    Limits* limits_ = nullptr;
    Entry* connection_ = nullptr;  // null: no limit for the connection
    Entry* token_ = nullptr;       // null: no limit for the token
    uint32_t max_message_bytes_ = 0;
    std::string token_name_;
  };

  // A stream's lease for `connection` and `principal`: ResourceExhausted
  // "limit --max-streams-per-connection (100) reached for connection
  // ipv4:127.0.0.1:5123" (or the token's limit) when it would be one too
  // many. Charges no message.
  [[nodiscard]] absl::StatusOr<Lease> Acquire(std::string_view connection,
                                              const Principal& principal);

  // One message outside a stream (Identify): as Lease::Charge of a lease
  // taken and released around it, without the stream limits.
  [[nodiscard]] absl::Status Charge(std::string_view connection,
                                    const Principal& principal, size_t bytes);

  // Entries held now (connections and tokens), after a sweep of those no
  // longer needed; for tests of the memory bound.
  size_t entries();

  const LimitsOptions& options() const { return options_; }

 private:
  enum class Kind { kConnection, kToken };
  using Map = std::unordered_map<std::string, Entry*>;

  // The message rate and stream limit for a key (0: none).
  struct KeyLimits {
    double rate = 0;
    uint32_t max_streams = 0;
    bool any() const { return rate > 0 || max_streams > 0; }
  };
  KeyLimits ConnectionLimits() const;
  KeyLimits TokenLimitsOf(const Principal& principal) const;

  int64_t Now() const;
  // The entry of `key`, made if new, with `limits` (a token's rate may
  // change with its tokens file). Null when `limits` sets nothing.
  Entry* Find(Map& map, Kind kind, std::string_view key,
              const KeyLimits& limits) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Removes every entry without streams whose bucket is full, once per
  // second (or now when `force`).
  void MaybeSweep(int64_t now, bool force) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // Drops `entry` if no stream holds it and its bucket is full.
  void MaybeForget(Entry* entry, int64_t now)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ReleaseLease(Entry* connection, Entry* token);
  // Both buckets, connection first; refunds the connection's message when
  // the token's bucket refuses.
  absl::Status ChargeBuckets(Entry* connection, Entry* token);
  void Refused(Limit limit) const;
  absl::Status BytesRefused(const std::string& token, uint32_t limit,
                            size_t bytes) const;

  const LimitsOptions options_;
  const OnRefusal on_refusal_;
  const Clock clock_;

  std::mutex mu_;
  Map connections_ ABSL_GUARDED_BY(mu_);
  Map tokens_ ABSL_GUARDED_BY(mu_);
  int64_t next_sweep_ns_ ABSL_GUARDED_BY(mu_) = 0;
};

}  // namespace wentwrong::service::security

#include "service/security/limits.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <utility>

#include "absl/strings/str_format.h"

namespace wentwrong::service::security {
namespace {

constexpr int64_t kSweepPeriodNs = 1'000'000'000;

int64_t SteadyNowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

}  // namespace

const char* LimitName(Limit limit) {
  switch (limit) {
    case Limit::kStreamsPerConnection:
      return "streams_per_connection";
    case Limit::kStreamsPerToken:
      return "streams_per_token";
    case Limit::kMessagesPerSecondPerConnection:
      return "messages_per_second_per_connection";
    case Limit::kMessagesPerSecondPerToken:
      return "messages_per_second_per_token";
    case Limit::kMessageBytesPerToken:
      return "message_bytes_per_token";
  }
  return "unknown";
}

// One connection's or token's stream count and message bucket. The count
// and the stream limit are guarded by Limits::mu_; the bucket is atomic,
// so that a lease charges without the lock.
struct Limits::Entry {
  Entry(Kind kind, std::string key) : kind(kind), key(std::move(key)) {}

  // Takes one message at `now`: false when the bucket is empty.
  bool Take(int64_t now) {
    const int64_t interval = interval_ns.load(std::memory_order_relaxed);
    if (interval == 0) return true;
    const int64_t capacity = capacity_ns.load(std::memory_order_relaxed);
    int64_t full_at = full_at_ns.load(std::memory_order_relaxed);
    for (;;) {
      const int64_t next = std::max(full_at, now) + interval;
      if (next - now > capacity) return false;
      if (full_at_ns.compare_exchange_weak(full_at, next,
                                           std::memory_order_relaxed)) {
        return true;
      }
    }
  }
  void Refund() {
    full_at_ns.fetch_sub(interval_ns.load(std::memory_order_relaxed),
                         std::memory_order_relaxed);
  }
  bool limits_rate() const {
    return interval_ns.load(std::memory_order_relaxed) != 0;
  }
  bool full(int64_t now) const {
    return full_at_ns.load(std::memory_order_relaxed) <= now;
  }

  const Kind kind;
  const std::string key;
  uint32_t streams = 0;      // guarded by Limits::mu_
  uint32_t max_streams = 0;  // guarded by Limits::mu_; 0: none
  // The token's own limits (from the tokens file), for the messages.
  std::atomic<bool> overridden{false};
  std::atomic<double> rate{0};
  // GCRA: a message costs interval_ns of refill time; the bucket is full
  // again at full_at_ns and holds capacity_ns of refill time.
  std::atomic<int64_t> interval_ns{0};  // 0: no rate limit
  std::atomic<int64_t> capacity_ns{0};
  std::atomic<int64_t> full_at_ns{0};
};

Limits::Limits(LimitsOptions options, OnRefusal on_refusal, Clock clock)
    : options_(options),
      on_refusal_(std::move(on_refusal)),
      clock_(clock ? std::move(clock) : Clock(SteadyNowNs)) {}

Limits::~Limits() {
  for (Map* map : {&connections_, &tokens_}) {
    for (auto& [key, entry] : *map) delete entry;
  }
}

int64_t Limits::Now() const { return clock_(); }

void Limits::Refused(Limit limit) const {
  if (on_refusal_) on_refusal_(limit);
}

Limits::KeyLimits Limits::ConnectionLimits() const {
  return {options_.max_messages_per_second_per_connection,
          options_.max_streams_per_connection};
}

Limits::KeyLimits Limits::TokenLimitsOf(const Principal& principal) const {
  const TokenLimits& own = principal.limits;
  return {
      own.max_messages_per_second > 0
          ? own.max_messages_per_second
          : options_.max_messages_per_second_per_token,
      own.max_streams > 0 ? own.max_streams : options_.max_streams_per_token};
}

Limits::Entry* Limits::Find(Map& map, Kind kind, std::string_view key,
                            const KeyLimits& limits) {
  if (!limits.any()) return nullptr;
  auto [it, added] = map.try_emplace(std::string(key), nullptr);
  if (added) it->second = new Entry(kind, it->first);
  Entry* entry = it->second;
  entry->max_streams = limits.max_streams;
  entry->rate.store(limits.rate, std::memory_order_relaxed);
  if (limits.rate > 0) {
    const int64_t interval =
        std::max<int64_t>(1, std::llround(1e9 / limits.rate));
    const double burst_ns = options_.message_burst_seconds * 1e9;
    entry->interval_ns.store(interval, std::memory_order_relaxed);
    entry->capacity_ns.store(
        std::max(interval, burst_ns >= 9e18 ? INT64_MAX / 2
                                            : static_cast<int64_t>(burst_ns)),
        std::memory_order_relaxed);
  } else {
    entry->interval_ns.store(0, std::memory_order_relaxed);
  }
  return entry;
}

void Limits::MaybeForget(Entry* entry, int64_t now) {
  if (entry == nullptr || entry->streams != 0 || !entry->full(now)) return;
  Map& map = entry->kind == Kind::kConnection ? connections_ : tokens_;
  map.erase(entry->key);
  delete entry;
}

void Limits::MaybeSweep(int64_t now, bool force) {
  if (!force && now < next_sweep_ns_) return;
  next_sweep_ns_ = now + kSweepPeriodNs;
  for (Map* map : {&connections_, &tokens_}) {
    for (auto it = map->begin(); it != map->end();) {
      Entry* entry = it->second;
      if (entry->streams == 0 && entry->full(now)) {
        it = map->erase(it);
        delete entry;
      } else {
        ++it;
      }
    }
  }
}

absl::StatusOr<Limits::Lease> Limits::Acquire(std::string_view connection,
                                              const Principal& principal) {
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t now = Now();
  MaybeSweep(now, false);
  Entry* conn =
      Find(connections_, Kind::kConnection, connection, ConnectionLimits());
  Entry* token =
      Find(tokens_, Kind::kToken, principal.name, TokenLimitsOf(principal));
  absl::Status refused;
  if (conn != nullptr && conn->max_streams != 0 &&
      conn->streams >= conn->max_streams) {
    Refused(Limit::kStreamsPerConnection);
    refused = absl::ResourceExhaustedError(absl::StrFormat(
        "limit --max-streams-per-connection (%d) reached for connection %s",
        conn->max_streams, connection));
  } else if (token != nullptr && token->max_streams != 0 &&
             token->streams >= token->max_streams) {
    Refused(Limit::kStreamsPerToken);
    refused = absl::ResourceExhaustedError(absl::StrFormat(
        "limit --max-streams-per-token (%d%s) reached for token '%s'",
        token->max_streams,
        principal.limits.max_streams > 0
            ? ": the token's max_streams in the tokens file"
            : "",
        principal.name));
  }
  if (!refused.ok()) {
    MaybeForget(conn, now);
    MaybeForget(token, now);
    return refused;
  }
  Lease lease;
  lease.limits_ = this;
  lease.connection_ = conn;
  lease.token_ = token;
  lease.max_message_bytes_ = principal.limits.max_message_bytes;
  lease.token_name_ = principal.name;
  if (conn != nullptr) ++conn->streams;
  if (token != nullptr) {
    ++token->streams;
    token->overridden.store(principal.limits.max_messages_per_second > 0,
                            std::memory_order_relaxed);
  }
  return lease;
}

void Limits::ReleaseLease(Entry* connection, Entry* token) {
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t now = Now();
  for (Entry* entry : {connection, token}) {
    if (entry == nullptr) continue;
    --entry->streams;
    MaybeForget(entry, now);
  }
  MaybeSweep(now, false);
}

absl::Status Limits::BytesRefused(const std::string& token, uint32_t limit,
                                  size_t bytes) const {
  Refused(Limit::kMessageBytesPerToken);
  return absl::ResourceExhaustedError(absl::StrFormat(
      "limit --max-message-bytes (%d: the token's max_message_bytes in the "
      "tokens file) exceeded by a message of %d bytes for token '%s'",
      limit, bytes, token));
}

absl::Status Limits::ChargeBuckets(Entry* connection, Entry* token) {
  const bool conn_rate = connection != nullptr && connection->limits_rate();
  const bool token_rate = token != nullptr && token->limits_rate();
  if (!conn_rate && !token_rate) return absl::OkStatus();
  const int64_t now = Now();
  if (conn_rate && !connection->Take(now)) {
    Refused(Limit::kMessagesPerSecondPerConnection);
    const double rate = connection->rate.load(std::memory_order_relaxed);
    return absl::ResourceExhaustedError(absl::StrFormat(
        "limit --max-messages-per-second-per-connection (%g, bursts of %g) "
        "reached for connection %s",
        rate, std::max(1.0, rate * options_.message_burst_seconds),
        connection->key));
  }
  if (token_rate && !token->Take(now)) {
    if (conn_rate) connection->Refund();
    Refused(Limit::kMessagesPerSecondPerToken);
    const double rate = token->rate.load(std::memory_order_relaxed);
    return absl::ResourceExhaustedError(absl::StrFormat(
        "limit --max-messages-per-second-per-token (%g%s, bursts of %g) "
        "reached for token '%s'",
        rate,
        token->overridden.load(std::memory_order_relaxed)
            ? ": the token's max_messages_per_second in the tokens file"
            : "",
        std::max(1.0, rate * options_.message_burst_seconds), token->key));
  }
  return absl::OkStatus();
}

absl::Status Limits::Charge(std::string_view connection,
                            const Principal& principal, size_t bytes) {
  const uint32_t max_bytes = principal.limits.max_message_bytes;
  if (max_bytes != 0 && bytes > max_bytes) {
    return BytesRefused(principal.name, max_bytes, bytes);
  }
  const KeyLimits conn_limits = ConnectionLimits();
  const KeyLimits token_limits = TokenLimitsOf(principal);
  if (conn_limits.rate <= 0 && token_limits.rate <= 0) {
    return absl::OkStatus();
  }
  std::lock_guard<std::mutex> lock(mu_);
  const int64_t now = Now();
  MaybeSweep(now, false);
  // Only the buckets matter here: an entry made for them alone goes again
  // once its bucket is full.
  Entry* conn = conn_limits.rate > 0 ? Find(connections_, Kind::kConnection,
                                            connection, conn_limits)
                                     : nullptr;
  Entry* token = token_limits.rate > 0
                     ? Find(tokens_, Kind::kToken, principal.name, token_limits)
                     : nullptr;
  if (token != nullptr && token->streams == 0) {
    token->overridden.store(principal.limits.max_messages_per_second > 0,
                            std::memory_order_relaxed);
  }
  absl::Status status = ChargeBuckets(conn, token);
  MaybeForget(conn, now);
  MaybeForget(token, now);
  return status;
}

size_t Limits::entries() {
  std::lock_guard<std::mutex> lock(mu_);
  MaybeSweep(Now(), true);
  return connections_.size() + tokens_.size();
}

// ---------------------------------------------------------------------------
// Lease

Limits::Lease::Lease(Lease&& other) noexcept
    : limits_(std::exchange(other.limits_, nullptr)),
      connection_(std::exchange(other.connection_, nullptr)),
      token_(std::exchange(other.token_, nullptr)),
      max_message_bytes_(std::exchange(other.max_message_bytes_, 0)),
      token_name_(std::move(other.token_name_)) {}

Limits::Lease& Limits::Lease::operator=(Lease&& other) noexcept {
  if (this != &other) {
    Release();
    limits_ = std::exchange(other.limits_, nullptr);
    connection_ = std::exchange(other.connection_, nullptr);
    token_ = std::exchange(other.token_, nullptr);
    max_message_bytes_ = std::exchange(other.max_message_bytes_, 0);
    token_name_ = std::move(other.token_name_);
  }
  return *this;
}

void Limits::Lease::Release() {
  if (limits_ == nullptr) return;
  if (connection_ != nullptr || token_ != nullptr) {
    limits_->ReleaseLease(connection_, token_);
  }
  limits_ = nullptr;
  connection_ = nullptr;
  token_ = nullptr;
  max_message_bytes_ = 0;
}

absl::Status Limits::Lease::Charge(size_t bytes) {
  if (limits_ == nullptr) return absl::OkStatus();
  if (max_message_bytes_ != 0 && bytes > max_message_bytes_) {
    return limits_->BytesRefused(token_name_, max_message_bytes_, bytes);
  }
  return limits_->ChargeBuckets(connection_, token_);
}

}  // namespace wentwrong::service::security

// The limits component alone, on a clock the test moves: stream leases per
// connection and per token, token buckets (refill, burst, refund), the
// tokens file's overrides, bytes per message, refusals counted by limit,
// and the entries forgotten once nothing needs them.
#include "service/security/limits.h"

#include <array>
#include <atomic>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace wentwrong::service::security {
namespace {

using ::testing::HasSubstr;

constexpr int64_t kSecond = 1'000'000'000;

Principal Token(const std::string& name, TokenLimits limits = {}) {
  Principal principal;
  principal.name = name;
  principal.scopes = static_cast<uint32_t>(Scope::kStream);
  principal.limits = limits;
  return principal;
}

// Limits on a clock that moves only when the test says, counting refusals.
class LimitsTest : public ::testing::Test {
 protected:
  void Make(LimitsOptions options) {
    limits_ = std::make_unique<Limits>(
        options, [this](Limit limit) { ++refusals_[static_cast<int>(limit)]; },
        [this] { return now_ns_.load(); });
  }
  void Advance(double seconds) {
    now_ns_ += static_cast<int64_t>(seconds * kSecond);
  }
  int Refusals(Limit limit) const {
    return refusals_[static_cast<int>(limit)].load();
  }
  // Messages `lease` may send now, at most `most`.
  static int ChargeUntilRefused(Limits::Lease& lease, int most,
                                absl::Status* refused) {
    for (int i = 0; i < most; ++i) {
      absl::Status status = lease.Charge();
      if (!status.ok()) {
        *refused = status;
        return i;
      }
    }
    return most;
  }

  std::atomic<int64_t> now_ns_{1000 * kSecond};
  std::array<std::atomic<int>, kNumLimits> refusals_{};
  std::unique_ptr<Limits> limits_;
};

TEST_F(LimitsTest, StreamsPerConnectionRefuseOneTooManyAndComeBack) {
  LimitsOptions options;
  options.max_streams_per_connection = 2;
  Make(options);
  const Principal anonymous = Token("anonymous");
  absl::StatusOr<Limits::Lease> a =
      limits_->Acquire("ipv4:1.2.3.4:5", anonymous);
  absl::StatusOr<Limits::Lease> b =
      limits_->Acquire("ipv4:1.2.3.4:5", anonymous);
  ASSERT_TRUE(a.ok()) << a.status();
  ASSERT_TRUE(b.ok()) << b.status();
  absl::StatusOr<Limits::Lease> c =
      limits_->Acquire("ipv4:1.2.3.4:5", anonymous);
  ASSERT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(c.status().message(),
            "limit --max-streams-per-connection (2) reached for connection "
            "ipv4:1.2.3.4:5");
  EXPECT_EQ(Refusals(Limit::kStreamsPerConnection), 1);
  // Another connection has places of its own.
  EXPECT_TRUE(limits_->Acquire("ipv4:1.2.3.4:6", anonymous).ok());
  // A lease released (here by moving over it) gives its place back.
  *a = Limits::Lease();
  absl::StatusOr<Limits::Lease> d =
      limits_->Acquire("ipv4:1.2.3.4:5", anonymous);
  EXPECT_TRUE(d.ok()) << d.status();
}

TEST_F(LimitsTest, StreamsPerTokenSpanConnectionsAndTheTokensOwnLimitWins) {
  LimitsOptions options;
  options.max_streams_per_token = 1;
  Make(options);
  const Principal a = Token("fleet-a");
  const Principal b = Token("fleet-b", {.max_streams = 3});
  absl::StatusOr<Limits::Lease> first = limits_->Acquire("c1", a);
  ASSERT_TRUE(first.ok());
  absl::StatusOr<Limits::Lease> second = limits_->Acquire("c2", a);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().message(),
            "limit --max-streams-per-token (1) reached for token 'fleet-a'");
  std::vector<Limits::Lease> held;
  for (int i = 0; i < 3; ++i) {
    absl::StatusOr<Limits::Lease> lease =
        limits_->Acquire(absl::StrCat("c", i), b);
    ASSERT_TRUE(lease.ok()) << i << ": " << lease.status();
    held.push_back(*std::move(lease));
  }
  absl::StatusOr<Limits::Lease> fourth = limits_->Acquire("c9", b);
  ASSERT_FALSE(fourth.ok());
  EXPECT_THAT(fourth.status().message(),
              HasSubstr("limit --max-streams-per-token (3: the token's "
                        "max_streams in the tokens file) reached for token "
                        "'fleet-b'"));
  EXPECT_EQ(Refusals(Limit::kStreamsPerToken), 2);
}

TEST_F(LimitsTest, TheBucketHoldsRateTimesBurstAndRefillsAtTheRate) {
  LimitsOptions options;
  options.max_messages_per_second_per_connection = 10;
  options.message_burst_seconds = 2;
  Make(options);
  absl::StatusOr<Limits::Lease> lease =
      limits_->Acquire("ipv4:10.0.0.1:40000", Token("anonymous"));
  ASSERT_TRUE(lease.ok());
  absl::Status refused;
  EXPECT_EQ(ChargeUntilRefused(*lease, 1000, &refused), 20);
  EXPECT_EQ(refused.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(refused.message(),
            "limit --max-messages-per-second-per-connection (10, bursts of "
            "20) reached for connection ipv4:10.0.0.1:40000");
  EXPECT_EQ(Refusals(Limit::kMessagesPerSecondPerConnection), 1);
  // A refused message takes nothing: 0.35 s later, three more.
  Advance(0.35);
  EXPECT_EQ(ChargeUntilRefused(*lease, 1000, &refused), 3);
  // Long enough to refill, the bucket holds no more than its burst.
  Advance(3600);
  EXPECT_EQ(ChargeUntilRefused(*lease, 1000, &refused), 20);
  // Paced at the rate, it never refuses.
  for (int i = 0; i < 500; ++i) {
    Advance(0.1);
    ASSERT_TRUE(lease->Charge().ok()) << i;
  }
}

TEST_F(LimitsTest, ALongBurstLetsAResumedStreamResendItsEpisode) {
  LimitsOptions options;
  options.max_messages_per_second_per_token = 10;  // a robot's 10 Hz
  options.message_burst_seconds = 60;
  Make(options);
  const Principal robot = Token("robot-7");
  {
    // The first stream, paced at 10 Hz for 30 s, then broken.
    absl::StatusOr<Limits::Lease> lease = limits_->Acquire("c1", robot);
    ASSERT_TRUE(lease.ok());
    for (int i = 0; i < 300; ++i) {
      Advance(0.1);
      ASSERT_TRUE(lease->Charge().ok()) << i;
    }
  }
  // The resumed stream resends those 300 at once, then goes on paced.
  absl::StatusOr<Limits::Lease> lease = limits_->Acquire("c2", robot);
  ASSERT_TRUE(lease.ok());
  for (int i = 0; i < 300; ++i) ASSERT_TRUE(lease->Charge().ok()) << i;
  for (int i = 0; i < 300; ++i) {
    Advance(0.1);
    ASSERT_TRUE(lease->Charge().ok()) << i;
  }
  // The bucket is 300 messages (and the last one's 0.1 s) short of full:
  // 299 more at once, then refused.
  absl::Status refused;
  EXPECT_EQ(ChargeUntilRefused(*lease, 10000, &refused), 299);
  EXPECT_THAT(refused.message(),
              HasSubstr("limit --max-messages-per-second-per-token (10, "
                        "bursts of 600) reached for token 'robot-7'"));
}

TEST_F(LimitsTest, ABucketHoldsAtLeastOneMessage) {
  LimitsOptions options;
  options.max_messages_per_second_per_connection = 0.5;
  options.message_burst_seconds = 1;
  Make(options);
  absl::StatusOr<Limits::Lease> lease = limits_->Acquire("c", Token("t"));
  ASSERT_TRUE(lease.ok());
  EXPECT_TRUE(lease->Charge().ok());
  EXPECT_FALSE(lease->Charge().ok());
  Advance(2);
  EXPECT_TRUE(lease->Charge().ok());
}

TEST_F(LimitsTest, ATokensRefusalGivesTheConnectionsMessageBack) {
  LimitsOptions options;
  options.max_messages_per_second_per_connection = 10;
  options.message_burst_seconds = 1;
  Make(options);
  // On one connection (a load balancer's): a token with its own rate of 5,
  // and one without any.
  absl::StatusOr<Limits::Lease> slow = limits_->Acquire(
      "balancer", Token("slow", {.max_messages_per_second = 5}));
  absl::StatusOr<Limits::Lease> other =
      limits_->Acquire("balancer", Token("other"));
  ASSERT_TRUE(slow.ok());
  ASSERT_TRUE(other.ok());
  absl::Status refused;
  EXPECT_EQ(ChargeUntilRefused(*slow, 100, &refused), 5);
  EXPECT_THAT(refused.message(),
              HasSubstr("limit --max-messages-per-second-per-token (5: the "
                        "token's max_messages_per_second in the tokens file, "
                        "bursts of 5) reached for token 'slow'"));
  EXPECT_EQ(ChargeUntilRefused(*slow, 100, &refused), 0);
  // The connection's bucket lost only the five taken.
  EXPECT_EQ(ChargeUntilRefused(*other, 100, &refused), 5);
  EXPECT_THAT(refused.message(),
              HasSubstr("--max-messages-per-second-per-connection"));
  EXPECT_EQ(Refusals(Limit::kMessagesPerSecondPerToken), 2);
  EXPECT_EQ(Refusals(Limit::kMessagesPerSecondPerConnection), 1);
}

TEST_F(LimitsTest, BytesPerMessageOnlyWhereTheTokenSetsThem) {
  Make(LimitsOptions{});
  absl::StatusOr<Limits::Lease> plain = limits_->Acquire("c", Token("plain"));
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->checks_bytes());
  EXPECT_TRUE(plain->Charge(100'000'000).ok());
  absl::StatusOr<Limits::Lease> small =
      limits_->Acquire("c", Token("small", {.max_message_bytes = 100}));
  ASSERT_TRUE(small.ok());
  EXPECT_TRUE(small->checks_bytes());
  EXPECT_TRUE(small->Charge(100).ok());
  absl::Status refused = small->Charge(101);
  EXPECT_EQ(refused.code(), absl::StatusCode::kResourceExhausted);
  EXPECT_EQ(refused.message(),
            "limit --max-message-bytes (100: the token's max_message_bytes "
            "in the tokens file) exceeded by a message of 101 bytes for "
            "token 'small'");
  // The same outside a stream.
  EXPECT_FALSE(
      limits_->Charge("c", Token("small", {.max_message_bytes = 100}), 101)
          .ok());
  EXPECT_EQ(Refusals(Limit::kMessageBytesPerToken), 2);
}

TEST_F(LimitsTest, MessagesOutsideStreamsShareTheBuckets) {
  LimitsOptions options;
  options.max_messages_per_second_per_token = 1;
  options.message_burst_seconds = 3;
  Make(options);
  const Principal a = Token("a");
  absl::StatusOr<Limits::Lease> lease = limits_->Acquire("c1", a);
  ASSERT_TRUE(lease.ok());
  EXPECT_TRUE(lease->Charge().ok());
  EXPECT_TRUE(limits_->Charge("c2", a, 10).ok());
  EXPECT_TRUE(limits_->Charge("c3", a, 10).ok());
  absl::Status refused = limits_->Charge("c4", a, 10);
  EXPECT_THAT(refused.message(),
              HasSubstr("--max-messages-per-second-per-token (1, bursts of 3) "
                        "reached for token 'a'"));
  EXPECT_FALSE(lease->Charge().ok());
}

TEST_F(LimitsTest, EntriesGoOnceNoStreamHoldsThemAndTheirBucketIsFull) {
  LimitsOptions options;
  options.max_streams_per_connection = 10;
  options.max_messages_per_second_per_token = 100;
  options.message_burst_seconds = 20;
  Make(options);
  // 1000 connections, one stream and one message each.
  for (int i = 0; i < 1000; ++i) {
    absl::StatusOr<Limits::Lease> lease =
        limits_->Acquire(absl::StrCat("ipv4:10.0.0.1:", i), Token("fleet"));
    ASSERT_TRUE(lease.ok()) << lease.status();
    ASSERT_TRUE(lease->Charge().ok());
  }
  // The connections went with their streams (no rate on them); the token
  // stays until its bucket refilled: 1000 messages at 100 a second.
  EXPECT_EQ(limits_->entries(), 1u);
  Advance(9.9);
  EXPECT_EQ(limits_->entries(), 1u);
  Advance(0.2);
  EXPECT_EQ(limits_->entries(), 0u);

  // Held by a stream, an entry stays however long it is idle.
  absl::StatusOr<Limits::Lease> held = limits_->Acquire("kept", Token("kept"));
  ASSERT_TRUE(held.ok());
  Advance(3600);
  EXPECT_EQ(limits_->entries(), 2u);
  held->Release();
  EXPECT_EQ(limits_->entries(), 0u);

  // Messages outside streams (Identify from many connections) make
  // entries that go within the burst time.
  LimitsOptions per_connection;
  per_connection.max_messages_per_second_per_connection = 10;
  per_connection.message_burst_seconds = 5;
  Make(per_connection);
  for (int i = 0; i < 1000; ++i) {
    ASSERT_TRUE(
        limits_->Charge(absl::StrCat("10.0.0.2:", i), Token("t"), 1).ok());
  }
  EXPECT_EQ(limits_->entries(), 1000u);
  Advance(0.11);  // one message refills in 0.1 s
  EXPECT_EQ(limits_->entries(), 0u);
}

TEST_F(LimitsTest, NoLimitsKeepNoEntries) {
  Make(LimitsOptions{});
  std::vector<Limits::Lease> leases;
  for (int i = 0; i < 100; ++i) {
    absl::StatusOr<Limits::Lease> lease =
        limits_->Acquire(absl::StrCat("c", i), Token("t"));
    ASSERT_TRUE(lease.ok());
    ASSERT_TRUE(lease->Charge(1 << 30).ok());
    leases.push_back(*std::move(lease));
  }
  EXPECT_EQ(limits_->entries(), 0u);
}

TEST_F(LimitsTest, TwoThreadsTakeExactlyTheBurst) {
  LimitsOptions options;
  options.max_messages_per_second_per_token = 1000;
  options.max_messages_per_second_per_connection = 1000;
  options.message_burst_seconds = 10;  // 10,000 messages; the clock stands
  Make(options);
  const Principal shared = Token("shared");
  std::atomic<int> taken{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      absl::StatusOr<Limits::Lease> lease =
          limits_->Acquire("balancer", shared);
      ASSERT_TRUE(lease.ok());
      for (int i = 0; i < 20'000; ++i) {
        if (lease->Charge().ok()) taken.fetch_add(1);
        if (i % 100 == t) {
          if (limits_->Charge("other", shared, 0).ok()) taken.fetch_add(1);
        }
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(taken.load(), 10'000);
  // The token and both connections: none is full again.
  EXPECT_EQ(limits_->entries(), 3u);
}

}  // namespace
}  // namespace wentwrong::service::security

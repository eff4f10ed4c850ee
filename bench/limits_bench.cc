// What the limits cost a message: the time of one Lease::Charge (the call
// the stream reactor makes for every request read) with 1 and 2 threads
// charging at once, each on a connection of its own and all with one
// token (a fleet's), so that the token's bucket is shared. Rates are high
// enough that nothing is refused: the figure is the cost of the check, in
// CPU time of the charging thread (so that waiting for a core on a shared
// machine does not count; contention between the two threads does).
//
//   limits_bench [--charges N] [--repeats R]
//
// --charges N   charges per thread per pass (default 5000000)
// --repeats R   passes per case; the median is reported (default 5)
//
// Cases: "none" (no limit set: the default flags), "connection" (a rate
// per connection only), "connection+token" (both buckets), and
// "connection+token+bytes" (also the token's bytes per message).
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "service/security/limits.h"

namespace wentwrong {
namespace {

using service::security::Limits;
using service::security::LimitsOptions;
using service::security::Principal;

[[noreturn]] void Fail(const std::string& message) {
  std::fprintf(stderr, "limits_bench: %s\n", message.c_str());
  std::exit(1);
}

struct Case {
  const char* name;
  LimitsOptions options;
  uint32_t max_message_bytes;
};

// CPU time of the calling thread (not counting the time it waited for a
// core: the machine is shared).
double ThreadCpuNs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e9 + static_cast<double>(ts.tv_nsec);
}

// CPU nanoseconds per charge of the slower thread, for one pass.
double Pass(const Case& c, int threads, long charges) {
  Limits limits(c.options);
  Principal fleet;
  fleet.name = "fleet";
  fleet.limits.max_message_bytes = c.max_message_bytes;
  std::vector<Limits::Lease> leases;
  for (int t = 0; t < threads; ++t) {
    absl::StatusOr<Limits::Lease> lease =
        limits.Acquire(absl::StrCat("ipv4:10.0.0.", t + 1, ":40000"), fleet);
    if (!lease.ok()) Fail(std::string(lease.status().message()));
    leases.push_back(*std::move(lease));
  }
  std::vector<double> ns(threads);
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t) {
    workers.emplace_back([&, t] {
      Limits::Lease& lease = leases[t];
      long refused = 0;
      const double start = ThreadCpuNs();
      for (long i = 0; i < charges; ++i) {
        const size_t bytes = lease.checks_bytes() ? 200 : 0;
        if (!lease.Charge(bytes).ok()) ++refused;
      }
      ns[t] = (ThreadCpuNs() - start) / static_cast<double>(charges);
      if (refused != 0) Fail("a charge was refused: raise the rates");
    });
  }
  for (std::thread& worker : workers) worker.join();
  return *std::max_element(ns.begin(), ns.end());
}

int Main(int argc, char** argv) {
  long charges = 5'000'000;
  int repeats = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--charges" && i + 1 < argc) {
      charges = std::atol(argv[++i]);
    } else if (arg == "--repeats" && i + 1 < argc) {
      repeats = std::atoi(argv[++i]);
    } else {
      Fail("usage: limits_bench [--charges N] [--repeats R]");
    }
  }
  if (charges <= 0 || repeats <= 0) Fail("--charges and --repeats: want > 0");
  LimitsOptions connection;
  connection.max_messages_per_second_per_connection = 1e12;
  LimitsOptions both = connection;
  both.max_messages_per_second_per_token = 1e12;
  const std::vector<Case> cases = {
      {"none", LimitsOptions{}, 0},
      {"connection", connection, 0},
      {"connection+token", both, 0},
      {"connection+token+bytes", both, 4096},
  };
  std::printf("%-24s %14s %14s\n", "case", "1 thread ns", "2 threads ns");
  for (const Case& c : cases) {
    double per_threads[2];
    for (int threads = 1; threads <= 2; ++threads) {
      std::vector<double> passes;
      for (int r = 0; r < repeats; ++r) {
        passes.push_back(Pass(c, threads, charges));
      }
      std::sort(passes.begin(), passes.end());
      per_threads[threads - 1] = passes[passes.size() / 2];
    }
    std::printf("%-24s %14.1f %14.1f\n", c.name, per_threads[0],
                per_threads[1]);
  }
  return 0;
}

}  // namespace
}  // namespace wentwrong

int main(int argc, char** argv) { return wentwrong::Main(argc, argv); }

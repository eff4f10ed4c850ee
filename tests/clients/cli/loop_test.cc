// The learning loop end to end (scripts/demo_loop.sh, `make demo-loop`): a
// real wentwrongd recording into a real store, SLIP episodes it does not
// know, feedback, `wentwrong promote`, a reload, and fresh SLIP episodes
// identified as SLIP. Once with an SQLite store, once with a PostgreSQL
// server this test starts.
#include <cstdlib>
#include <regex>
#include <string>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/clients/cli/command_runner.h"
#include "tests/service/store/postgres_server.h"

namespace wentwrong::cli {
namespace {

struct Figures {
  int before = -1, before_total = -1, after = -1, after_total = -1;
};

// Runs the demo with `store` (empty: its SQLite default).
testing::CommandResult RunLoop(const std::string& store) {
  const auto scratch = testing::ScratchDir();
  const std::string cmd = absl::StrCat(
      store.empty() ? "" : absl::StrCat("DEMO_LOOP_STORE='", store, "' "),
      "TMPDIR='", scratch.string(), "' '",
      (testing::SourceDir() / "scripts" / "demo_loop.sh").string(), "' '",
      testing::BinDir().parent_path().string(), "' >'",
      (scratch / "out.txt").string(), "' 2>&1");
  const int status = std::system(cmd.c_str());
  testing::CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = testing::Slurp(scratch / "out.txt");
  std::filesystem::remove_all(scratch);
  return r;
}

Figures Parse(const std::string& out) {
  Figures f;
  const std::regex line(
      R"(SLIP identified as SLIP before (\d+)/(\d+).*after promotion (\d+)/(\d+))");
  std::smatch m;
  if (std::regex_search(out, m, line)) {
    f.before = std::stoi(m[1]);
    f.before_total = std::stoi(m[2]);
    f.after = std::stoi(m[3]);
    f.after_total = std::stoi(m[4]);
  }
  return f;
}

void ExpectTheLoopTaught(const testing::CommandResult& r) {
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Figures f = Parse(r.out);
  ASSERT_EQ(f.before_total, 16) << r.out;
  ASSERT_EQ(f.after_total, 10) << r.out;
  // The served set has no SLIP class: it cannot name it.
  EXPECT_EQ(f.before, 0) << r.out;
  EXPECT_GE(f.after, 6) << r.out;
  // 16 SLIP and 2 of each known cause: 1 in 2 of each held out.
  EXPECT_NE(r.out.find("22 labelled episodes; 1 in 2 of each cause held out: "
                       "11 held out, 11 to train on"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("== promoted: default version"), std::string::npos);
  EXPECT_NE(r.out.find("   serving default version"), std::string::npos);
  // The gate: the crippled candidate is refused.
  EXPECT_NE(r.out.find("== not promoted: the candidate"), std::string::npos)
      << r.out;
  // The figures of both sides.
  EXPECT_NE(r.out.find("== served    "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("== candidate "), std::string::npos) << r.out;
}

TEST(LoopTest, SqliteStoreTeachesTheNewCause) {
  ExpectTheLoopTaught(RunLoop(""));
}

TEST(LoopTest, PostgresStoreTeachesTheNewCause) {
  ::wentwrong::testing::PostgresServer server;
  const absl::Status started = server.Start();
  ASSERT_TRUE(started.ok()) << started;
  ExpectTheLoopTaught(RunLoop(server.url()));
}

}  // namespace
}  // namespace wentwrong::cli

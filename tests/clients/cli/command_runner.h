// Runs the `wentwrong` binary for end-to-end tests of its commands.
#pragma once

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"

namespace wentwrong::cli::testing {

struct CommandResult {
  int exit_code = -1;
  std::string out;  // stdout
  std::string err;  // stderr
};

inline std::string Slurp(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), {}};
}

// $WENTWRONG_BIN_DIR, else the build tree's bin/ beside this test's tests/.
inline std::filesystem::path BinDir() {
  const char* dir = std::getenv("WENTWRONG_BIN_DIR");
  if (dir != nullptr) return dir;
  return std::filesystem::read_symlink("/proc/self/exe")
             .parent_path()
             .parent_path() /
         "bin";
}

inline std::filesystem::path SourceDir() {
  const char* dir = std::getenv("WENTWRONG_SOURCE_DIR");
  return dir != nullptr ? dir : ".";
}

// A fresh scratch folder for the running test.
inline std::filesystem::path ScratchDir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const auto dir = std::filesystem::temp_directory_path() /
                   absl::StrCat("ww_cli_", ::getpid(), "_",
                                info->test_suite_name(), "_", info->name());
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

// Runs `wentwrong <args>` (args already shell-quoted where needed) in
// `scratch`, capturing stdout and stderr.
inline CommandResult RunWentwrong(const std::string& args,
                                  const std::filesystem::path& scratch) {
  const auto out = scratch / "stdout.txt";
  const auto err = scratch / "stderr.txt";
  const std::string cmd =
      absl::StrCat("'", (BinDir() / "wentwrong").string(), "' ", args, " >'",
                   out.string(), "' 2>'", err.string(), "'");
  const int status = std::system(cmd.c_str());
  CommandResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.out = Slurp(out);
  r.err = Slurp(err);
  return r;
}

// The sample data set shipped under data/sample, or, while it is absent, a
// small simulated one made in `scratch`.
inline std::filesystem::path SampleData(const std::filesystem::path& scratch) {
  const auto sample = SourceDir() / "data" / "sample";
  if (std::filesystem::exists(sample / "manifest.jsonl")) return sample;
  const CommandResult r = RunWentwrong(
      absl::StrCat("simulate --seed 5 --episodes-dis 4 --episodes-loc 4 "
                   "--episodes-tower 4 --out '",
                   (scratch / "sample").string(), "'"),
      scratch);
  EXPECT_EQ(r.exit_code, 0) << r.err;
  return scratch / "sample";
}

}  // namespace wentwrong::cli::testing

// wentwrong export: the episodes an episode store recorded as a data set
// folder (docs/store.md, "Export").
#include <cstdio>
#include <string>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "clients/cli/commands.h"
#include "common/flags.h"
#include "service/store/export.h"

namespace wentwrong::cli {
namespace {

constexpr char kUsage[] =
    "wentwrong export --store URL --out DIR [--labelled-only] [--since T] "
    "[--until T]";

// RFC 3339 or seconds since 1970, as microseconds; 0 for empty.
absl::StatusOr<int64_t> ParseTime(const std::string& flag,
                                  const std::string& text) {
  if (text.empty()) return 0;
  double seconds = 0;
  if (absl::SimpleAtod(text, &seconds) && seconds >= 0) {
    return static_cast<int64_t>(seconds * 1e6);
  }
  absl::Time time;
  std::string error;
  if (absl::ParseTime(absl::RFC3339_full, text, &time, &error)) {
    return absl::ToUnixMicros(time);
  }
  return absl::InvalidArgumentError(absl::StrCat(
      "--", flag, " \"", text,
      "\": want RFC 3339 (2026-12-22T08:00:00Z) or seconds since 1970"));
}

}  // namespace

int RunExport(const Args& args) {
  std::string url, out, since, until, name = "fleet";
  bool labelled_only = false;
  FlagSet flags(kUsage);
  flags.AddString("store", &url,
                  "the episode store: sqlite:PATH or postgresql://...");
  flags.AddString("out", &out, "folder to write the data set to");
  flags.AddBool("labelled-only", &labelled_only,
                "only episodes an operator labelled (else unlabelled ones "
                "carry their served verdict)");
  flags.AddString("since", &since,
                  "only episodes started at or after (RFC 3339 or seconds)");
  flags.AddString("until", &until, "only episodes started before");
  flags.AddString("name", &name, "the data set's name (dataset.json)");
  flags.Require("store");
  flags.Require("out");
  absl::Status parsed = flags.Parse(args);
  if (flags.help_requested()) {
    std::printf("%s", flags.Usage().c_str());
    return 0;
  }
  store::ExportOptions options;
  options.labelled_only = labelled_only;
  options.name = name;
  if (parsed.ok()) {
    absl::StatusOr<int64_t> s = ParseTime("since", since);
    absl::StatusOr<int64_t> u = ParseTime("until", until);
    parsed = !s.ok() ? s.status() : u.status();
    if (parsed.ok()) {
      options.since_us = *s;
      options.until_us = *u;
    }
  }
  if (!parsed.ok()) {
    std::fprintf(stderr, "wentwrong export: %s\n\n%s",
                 std::string(parsed.message()).c_str(), flags.Usage().c_str());
    return 2;
  }
  absl::StatusOr<std::unique_ptr<store::EpisodeStore>> opened =
      store::OpenEpisodeStore(url);
  if (!opened.ok()) {
    std::fprintf(stderr, "wentwrong export: --store %s: %s\n", url.c_str(),
                 std::string(opened.status().message()).c_str());
    return absl::IsInvalidArgument(opened.status()) ? 2 : 1;
  }
  absl::StatusOr<store::ExportResult> result =
      store::ExportEpisodes(**opened, options);
  if (!result.ok()) {
    std::fprintf(stderr, "wentwrong export: %s\n",
                 std::string(result.status().message()).c_str());
    return 1;
  }
  for (const std::string& line : result->skipped) {
    std::printf("left out %s\n", line.c_str());
  }
  if (result->dataset.episodes.empty()) {
    std::fprintf(stderr, "wentwrong export: no episode to export\n");
    return 1;
  }
  if (absl::Status written = store::WriteExport(*result, out); !written.ok()) {
    std::fprintf(stderr, "wentwrong export: %s\n",
                 std::string(written.message()).c_str());
    return 1;
  }
  size_t labelled = 0;
  for (bool l : result->labelled) labelled += l ? 1 : 0;
  std::printf("wrote %s: %zu episodes (%zu labelled), classes", out.c_str(),
              result->dataset.episodes.size(), labelled);
  for (const std::string& c : result->dataset.info.classes()) {
    std::printf(" %s", c.c_str());
  }
  std::printf("\n");
  return 0;
}

}  // namespace wentwrong::cli

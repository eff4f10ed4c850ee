// wentwrong: the command line: offline (simulate, import-csv, train, eval)
// and against a running wentwrongd (replay, load); on its episode store
// (export).
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "clients/cli/commands.h"

namespace {

struct Command {
  const char* name;
  int (*run)(const wentwrong::cli::Args&);
  const char* summary;
};

constexpr Command kCommands[] = {
    {"simulate", wentwrong::cli::RunSimulate,
     "make a data set of simulated manipulation episodes"},
    {"import-csv", wentwrong::cli::RunImportCsv,
     "turn a CSV time series into a data set"},
    {"train", wentwrong::cli::RunTrain, "train engines on a data set"},
    {"eval", wentwrong::cli::RunEval,
     "run the paper's evaluation protocol and write a report"},
    {"replay", wentwrong::cli::RunReplay,
     "stream recorded episodes to wentwrongd and print its verdicts"},
    {"load", wentwrong::cli::RunLoad,
     "drive wentwrongd with many robots and measure it"},
    {"export", wentwrong::cli::RunExport,
     "write the episodes a store recorded as a data set"},
    {"promote", wentwrong::cli::RunPromote,
     "retrain a served model set with the store's labelled episodes and "
     "write it as a new version if it is not worse"},
#ifdef WENTWRONG_WITH_ROS
    {"export-rosbag", wentwrong::cli::RunExportRosbag,
     "write a data set's episodes to a ROS 1 bag"},
    {"import-rosbag", wentwrong::cli::RunImportRosbag,
     "turn a ROS 1 bag into a data set"},
#endif
};

void PrintUsage(FILE* out) {
  std::fprintf(out,
               "usage: wentwrong <command> [flags]   (wentwrong <command> "
               "--help for its flags)\n\ncommands:\n");
  for (const Command& c : kCommands) {
    std::fprintf(out, "  %-13s %s\n", c.name, c.summary);
  }
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "help") == 0) {
    PrintUsage(argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::vector<std::string> args(argv + 2, argv + argc);
  for (const Command& c : kCommands) {
    if (std::strcmp(argv[1], c.name) == 0) return c.run(args);
  }
  std::fprintf(stderr, "wentwrong: unknown command \"%s\"\n\n", argv[1]);
  PrintUsage(stderr);
  return 2;
}

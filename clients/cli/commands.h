// The `wentwrong` subcommands. Each takes its arguments after the
// subcommand name and returns the process exit code (0 ok, 1 failed, 2 usage).
#pragma once

#include <string>
#include <vector>

namespace wentwrong::cli {

using Args = std::vector<std::string>;

int RunSimulate(const Args& args);   // simulate_command.cc
int RunImportCsv(const Args& args);  // import_csv_command.cc
int RunTrain(const Args& args);      // train_command.cc
int RunEval(const Args& args);       // eval_command.cc
int RunReplay(const Args& args);     // replay_command.cc
int RunLoad(const Args& args);       // load_command.cc
int RunExport(const Args& args);     // export_command.cc
int RunPromote(const Args& args);    // promote_command.cc
// rosbag_commands.cc, built with ROS 1 (WENTWRONG_WITH_ROS).
int RunExportRosbag(const Args& args);
int RunImportRosbag(const Args& args);

}  // namespace wentwrong::cli

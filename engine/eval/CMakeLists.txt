# Metrics, splits and the report: no engine code, testable on their own.
find_package(nlohmann_json 3 REQUIRED)
add_library(wentwrong_eval_report metrics.cc summary.cc split.cc heatmap.cc report.cc
  detection_summary.cc verdict_summary.cc verdict_report.cc)
target_link_libraries(wentwrong_eval_report
  PUBLIC wentwrong_core wentwrong_identify_base absl::status absl::statusor
  PRIVATE absl::strings absl::str_format nlohmann_json::nlohmann_json
          opencv_core opencv_imgproc opencv_imgcodecs)

# The paper's protocol: splits, training, labelling, voting, summaries.
add_library(wentwrong_eval protocol.cc detection.cc baseline.cc tune.cc verdict_eval.cc)
target_link_libraries(wentwrong_eval
  PUBLIC wentwrong_eval_report wentwrong_train wentwrong_data
         wentwrong_identify_base wentwrong_detect
  PRIVATE wentwrong_engines wentwrong_features absl::strings Threads::Threads
          opencv_core opencv_ml)

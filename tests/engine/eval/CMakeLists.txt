find_package(nlohmann_json 3 REQUIRED)
ww_test(metrics_test metrics_test.cc LIBS wentwrong_eval_report)
ww_test(split_test split_test.cc LIBS wentwrong_eval_report)
ww_test(report_test report_test.cc
  LIBS wentwrong_eval_report nlohmann_json::nlohmann_json opencv_imgcodecs)
ww_test(protocol_test protocol_test.cc LIBS wentwrong_eval wentwrong_engines)
ww_test(detection_test detection_test.cc LIBS wentwrong_eval wentwrong_engines)
ww_test(tune_test tune_test.cc LIBS wentwrong_eval wentwrong_engines)

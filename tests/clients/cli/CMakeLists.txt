find_package(nlohmann_json 3 REQUIRED)
ww_test(train_command_test train_command_test.cc
  LIBS wentwrong_model_files opencv_imgcodecs absl::strings)
ww_test(eval_command_test eval_command_test.cc
  LIBS nlohmann_json::nlohmann_json opencv_imgcodecs absl::strings)
if(TARGET wentwrong)
  add_dependencies(train_command_test wentwrong)
  add_dependencies(eval_command_test wentwrong)
endif()
# eval's verdict against a real wentwrongd serving the same models.
ww_test(eval_verdict_test eval_verdict_test.cc
  LIBS nlohmann_json::nlohmann_json absl::strings)
if(TARGET wentwrong AND TARGET wentwrongd)
  add_dependencies(eval_verdict_test wentwrong wentwrongd)
endif()
# promote's refusals, and the learning loop end to end (scripts/demo_loop.sh
# against a real wentwrongd, an SQLite store and a PostgreSQL server).
ww_test(promote_command_test promote_command_test.cc
  LIBS nlohmann_json::nlohmann_json absl::strings)
ww_test(loop_test loop_test.cc LIBS absl::strings absl::status absl::str_format)
if(TARGET wentwrong AND TARGET wentwrongd)
  add_dependencies(promote_command_test wentwrong)
  add_dependencies(loop_test wentwrong wentwrongd)
endif()

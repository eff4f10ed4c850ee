# The episode store on real databases: SQLite files in fresh folders and a
# PostgreSQL server each program starts (initdb, pg_ctl) on a free loopback
# port and stops at its end. Each program is one ctest test, not one per
# test case, so that it starts its PostgreSQL once (about 4 s) rather than
# once per case.
find_package(SQLite3 REQUIRED)
add_library(wentwrong_store_test_util store_test_util.cc)
target_link_libraries(wentwrong_store_test_util
  PUBLIC wentwrong_proto GTest::gtest absl::status absl::strings
         absl::str_format)
function(ww_store_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} wentwrong_store_test_util
                        GTest::gtest_main GTest::gmock)
  target_compile_options(${name} PRIVATE ${WENTWRONG_TEST_COMPILE_OPTIONS})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  add_test(NAME ${name} COMMAND ${name} WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "WENTWRONG_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endfunction()
ww_store_test(episode_store_test episode_store_test.cc
              LIBS wentwrong_store SQLite::SQLite3)
ww_store_test(recorder_test recorder_test.cc LIBS wentwrong_store)
ww_store_test(export_test export_test.cc LIBS wentwrong_store_export)
ww_store_test(feedback_test feedback_test.cc LIBS wentwrong_store)
ww_store_test(summary_test summary_test.cc LIBS wentwrong_store)

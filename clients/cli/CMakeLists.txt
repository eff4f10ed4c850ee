add_library(wentwrong_cli_flags flags.cc)
target_link_libraries(wentwrong_cli_flags PUBLIC absl::status absl::strings absl::str_format)

set(WENTWRONG_CLI_SOURCES
  main.cc
  simulate_command.cc
  import_csv_command.cc
  train_command.cc
  eval_command.cc)
# While the tree is assembled a command file may be missing; the binary is
# defined once all of them exist.
set(missing_cli_sources "")
foreach(src ${WENTWRONG_CLI_SOURCES})
  if(NOT EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${src})
    list(APPEND missing_cli_sources ${src})
  endif()
endforeach()
if(missing_cli_sources)
  message(WARNING "wentwrong binary skipped; missing: ${missing_cli_sources}")
else()
  add_executable(wentwrong ${WENTWRONG_CLI_SOURCES})
  target_link_libraries(wentwrong PRIVATE
    wentwrong_cli_flags wentwrong_sim wentwrong_data wentwrong_features
    wentwrong_engines wentwrong_model wentwrong_train wentwrong_eval)
endif()

# libFuzzer targets (WENTWRONG_FUZZ=ON with clang; `make fuzz` runs them,
# docs/reliability.md). Each is a program taking libFuzzer's flags and a
# corpus folder; scripts/fuzz_corpus.sh makes the seed corpora.
add_library(wentwrong_fuzz_models fuzz_models.cc)
target_link_libraries(wentwrong_fuzz_models
  PUBLIC wentwrong_session PRIVATE wentwrong_model)
target_compile_definitions(wentwrong_fuzz_models
  PRIVATE WENTWRONG_FUZZ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

function(ww_fuzz name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS} fuzz_init.cc)
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} protobuf::libprotobuf)
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endfunction()

ww_fuzz(session_fuzz session_fuzz.cc LIBS wentwrong_fuzz_models wentwrong_session)
ww_fuzz(jsonl_step_fuzz jsonl_step_fuzz.cc LIBS wentwrong_data protobuf::libprotobuf)
ww_fuzz(raw_stream_fuzz raw_stream_fuzz.cc LIBS wentwrong_data)
ww_fuzz(csv_import_fuzz csv_import_fuzz.cc LIBS wentwrong_data)
ww_fuzz(bundle_fuzz bundle_fuzz.cc LIBS wentwrong_model_files wentwrong_engines)
ww_fuzz(identify_json_fuzz identify_json_fuzz.cc
  LIBS wentwrong_fuzz_models wentwrong_session protobuf::libprotobuf)

add_custom_target(fuzz_targets DEPENDS session_fuzz jsonl_step_fuzz
  raw_stream_fuzz csv_import_fuzz bundle_fuzz identify_json_fuzz fuzz_corpus)

# The seed corpora's maker (scripts/fuzz_corpus.sh runs it).
add_executable(fuzz_corpus fuzz_corpus.cc)
target_link_libraries(fuzz_corpus PRIVATE wentwrong_client wentwrong_data
  wentwrong_model_files protobuf::libprotobuf)
set_target_properties(fuzz_corpus PROPERTIES
  RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)

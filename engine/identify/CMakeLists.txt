# The Engine interface, the vote and the episode's verdict, shared by every
# engine, the service and the evaluation.
add_library(wentwrong_identify_base vote.cc verdict.cc)
target_link_libraries(wentwrong_identify_base PUBLIC wentwrong_core wentwrong_proto absl::status absl::statusor
  PRIVATE absl::strings)

add_subdirectory(lstm)
add_subdirectory(hmm)
add_subdirectory(crf)

# The registry: one line per engine in registry.cc, one library here.
add_library(wentwrong_engines registry.cc)
target_link_libraries(wentwrong_engines
  PUBLIC wentwrong_identify_base
  PRIVATE absl::strings wentwrong_lstm wentwrong_hmm wentwrong_crf)

# The Engine interface, the vote, the consensus weights and the episode's
# verdict, shared by every engine, the service and the evaluation.
add_library(wentwrong_identify_base vote.cc train_scores.cc consensus.cc verdict.cc)
target_link_libraries(wentwrong_identify_base PUBLIC wentwrong_core wentwrong_proto absl::status absl::statusor
  PRIVATE absl::strings)

add_subdirectory(lstm)
add_subdirectory(hmm)
add_subdirectory(crf)
add_subdirectory(forest)

# The registry: one line per engine in registry.cc, one library here.
add_library(wentwrong_engines registry.cc)
target_link_libraries(wentwrong_engines
  PUBLIC wentwrong_identify_base
  PRIVATE absl::strings wentwrong_lstm wentwrong_hmm wentwrong_crf
          wentwrong_forest)

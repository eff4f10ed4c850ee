# Evidence: the symptoms behind a verdict, read from the fused stream.
add_library(wentwrong_evidence evidence.cc evidence_explain.cc)
target_link_libraries(wentwrong_evidence
  PUBLIC wentwrong_proto
  PRIVATE absl::strings absl::str_format)

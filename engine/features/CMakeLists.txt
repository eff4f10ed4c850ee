# Feature encoders (manipulation/v1, generic/v1) and schema fitting.
add_library(wentwrong_features
  encoder.cc
  manipulation_encoder.cc
  generic_encoder.cc
  generic_v2_encoder.cc)
target_link_libraries(wentwrong_features
  PUBLIC wentwrong_data wentwrong_proto wentwrong_core absl::status absl::statusor
  PRIVATE absl::strings absl::flat_hash_map absl::flat_hash_set)

# Anomaly detection: nominal HMMs per action and expectation rules.
add_library(wentwrong_detect
  detector.cc
  detector_bundle.cc
  detector_model.cc
  detector_train.cc
  expectations.cc)
target_link_libraries(wentwrong_detect
  PUBLIC wentwrong_core wentwrong_proto wentwrong_data absl::status absl::statusor
  PRIVATE wentwrong_hmm wentwrong_features wentwrong_train wentwrong_model_files
          absl::flat_hash_map
          absl::strings absl::str_format)
target_compile_options(wentwrong_detect PRIVATE -Wno-maybe-uninitialized)

# Raw sensor samples fused onto the 10 Hz observation tick: sound (MFCC and
# an SVM, OpenCV), proprioception, the vision world model and the aligner.
add_library(wentwrong_fusion
  sound_features.cc
  sound_classifier.cc
  sound_stream.cc
  proprioception.cc
  world_model.cc
  raw_fusion.cc
  raw_validate.cc)
target_link_libraries(wentwrong_fusion
  PUBLIC wentwrong_core wentwrong_proto absl::status absl::statusor
  PRIVATE opencv_core opencv_ml absl::strings absl::str_format)

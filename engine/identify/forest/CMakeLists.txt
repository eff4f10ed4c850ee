# The forest engine: OpenCV's random trees trained on every step
# (forest_train), flattened into arrays that serving walks (forest_model),
# its hyper-parameters (forest_params) and the Engine and registry entry.
add_library(wentwrong_forest
  forest_model.cc
  forest_params.cc
  forest_train.cc
  forest_engine.cc)
target_link_libraries(wentwrong_forest
  PUBLIC wentwrong_identify_base wentwrong_core wentwrong_proto
         absl::status absl::statusor
  PRIVATE opencv_core opencv_ml absl::strings)

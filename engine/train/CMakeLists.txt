# Training curves: CSV and PNG plots (no engine code).
add_library(wentwrong_train_curve curve.cc)
target_link_libraries(wentwrong_train_curve
  PUBLIC wentwrong_identify_base absl::status
  PRIVATE absl::strings absl::str_format opencv_core opencv_imgproc
          opencv_imgcodecs)

# The train pipeline: schema fitting, encoding, training, provenance.
add_library(wentwrong_train train.cc params.cc)
target_compile_definitions(wentwrong_train
  PRIVATE WENTWRONG_VERSION="${PROJECT_VERSION}")
target_link_libraries(wentwrong_train
  PUBLIC wentwrong_train_curve wentwrong_data wentwrong_identify_base
         wentwrong_engines wentwrong_proto absl::statusor
  PRIVATE wentwrong_features wentwrong_model_files absl::strings)

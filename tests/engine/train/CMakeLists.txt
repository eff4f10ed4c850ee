ww_test(train_test train_test.cc
  LIBS wentwrong_train wentwrong_engines wentwrong_model_files absl::strings)
ww_test(curve_test curve_test.cc
  LIBS wentwrong_train_curve opencv_imgcodecs)

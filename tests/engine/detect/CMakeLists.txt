ww_test(detector_test detector_test.cc
  LIBS wentwrong_detect wentwrong_features wentwrong_model_files)

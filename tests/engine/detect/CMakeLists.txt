ww_test(detector_test detector_test.cc
  LIBS wentwrong_detect wentwrong_features wentwrong_model_files)
ww_test(detector_sim_test detector_sim_test.cc
  LIBS wentwrong_detect wentwrong_sim wentwrong_features wentwrong_train
       wentwrong_model_files)
ww_test(expectations_test expectations_test.cc LIBS wentwrong_detect)
ww_test(detector_context_test detector_context_test.cc
  LIBS wentwrong_detect wentwrong_features)

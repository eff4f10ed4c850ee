ww_test(crf_features_test crf_features_test.cc LIBS wentwrong_crf)
ww_test(crf_model_test crf_model_test.cc LIBS wentwrong_crf)
ww_test(crf_engine_test crf_engine_test.cc LIBS wentwrong_crf absl::strings)
ww_test(crf_export_test crf_export_test.cc LIBS wentwrong_crf)

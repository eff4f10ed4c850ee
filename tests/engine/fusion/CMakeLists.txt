# Tests of engine/fusion.
ww_test(fusion_sound_features_test sound_features_test.cc
  LIBS wentwrong_fusion opencv_core)
ww_test(fusion_sound_stream_test sound_stream_test.cc LIBS wentwrong_fusion)
ww_test(fusion_sound_classifier_test sound_classifier_test.cc
  LIBS wentwrong_fusion wentwrong_sim_sound wentwrong_model_files)
ww_test(fusion_proprioception_test proprioception_test.cc
  LIBS wentwrong_fusion)
ww_test(fusion_world_model_test world_model_test.cc LIBS wentwrong_fusion)
ww_test(fusion_raw_validate_test raw_validate_test.cc LIBS wentwrong_fusion)
ww_test(fusion_raw_fusion_test raw_fusion_test.cc LIBS wentwrong_fusion)
ww_test(fusion_raw_fusion_sim_test raw_fusion_sim_test.cc
  LIBS wentwrong_fusion wentwrong_sim wentwrong_model wentwrong_features
  wentwrong_engines wentwrong_data)

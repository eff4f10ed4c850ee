ww_test(sim_world_test world_test.cc LIBS wentwrong_sim)
ww_test(sim_sensors_test sensors_test.cc LIBS wentwrong_sim)
ww_test(sim_simulator_test simulator_test.cc LIBS wentwrong_sim wentwrong_data)
ww_test(sim_sample_test sample_test.cc LIBS wentwrong_sim wentwrong_data)
# data/sample/ was made by the release build (GCC, -O3): the simulator's
# floating point rounds otherwise under clang or a sanitizer's -O1, and one
# episode comes out two steps shorter. Elsewhere the comparison is skipped.
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND NOT WENTWRONG_SANITIZER_BUILD)
  target_compile_definitions(sim_sample_test PRIVATE
    WENTWRONG_BUILT_AS_THE_SAMPLE_WAS=1)
endif()
ww_test(sim_audio_synth_test audio_synth_test.cc LIBS wentwrong_sim)
ww_test(sim_raw_streams_test raw_streams_test.cc LIBS wentwrong_sim)
ww_test(sim_slip_test slip_test.cc LIBS wentwrong_sim wentwrong_data)

ww_test(sim_world_test world_test.cc LIBS wentwrong_sim)
ww_test(sim_sensors_test sensors_test.cc LIBS wentwrong_sim)
ww_test(sim_simulator_test simulator_test.cc LIBS wentwrong_sim wentwrong_data)
ww_test(sim_sample_test sample_test.cc LIBS wentwrong_sim wentwrong_data)

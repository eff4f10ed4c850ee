# The C++ client library: the request stream of an episode, streaming it to
# a real in-process server, and the replay and load commands end to end
# against a wentwrongd process; the shipped model set.
ww_test(episode_requests_test episode_requests_test.cc LIBS wentwrong_client)
ww_test(episode_client_test episode_client_test.cc
  LIBS wentwrong_client wentwrong_server wentwrong_test_models)
target_compile_options(episode_client_test PRIVATE -Wno-maybe-uninitialized)
ww_test(client_commands_test client_commands_test.cc
  LIBS wentwrong_test_models absl::strings absl::status)
target_compile_options(client_commands_test PRIVATE -Wno-maybe-uninitialized)
if(TARGET wentwrong AND TARGET wentwrongd)
  add_dependencies(client_commands_test wentwrong wentwrongd)
endif()
ww_test(shipped_models_test shipped_models_test.cc
  LIBS wentwrong_session wentwrong_engines wentwrong_model)
target_compile_options(shipped_models_test PRIVATE -Wno-maybe-uninitialized)
ww_test(load_generator_test load_generator_test.cc
  LIBS wentwrong_client wentwrong_server wentwrong_test_models)
target_compile_options(load_generator_test PRIVATE -Wno-maybe-uninitialized)
# Streams resumed across replicas: two real servers on loopback ports.
ww_test(resilient_stream_test resilient_stream_test.cc
  LIBS wentwrong_client wentwrong_server_test_util)
target_compile_options(resilient_stream_test PRIVATE -Wno-maybe-uninitialized)
ww_test(load_generator_mix_test load_generator_mix_test.cc
  LIBS wentwrong_client wentwrong_server wentwrong_test_models)
target_compile_options(load_generator_mix_test PRIVATE -Wno-maybe-uninitialized)

# The C++ client library: the request stream of an episode, streaming it to
# a real in-process server, and the replay and load commands end to end
# against a wentwrongd process; the shipped model set.
ww_test(episode_requests_test episode_requests_test.cc LIBS wentwrong_client)
ww_test(shipped_models_test shipped_models_test.cc
  LIBS wentwrong_session wentwrong_engines wentwrong_model)
target_compile_options(shipped_models_test PRIVATE -Wno-maybe-uninitialized)

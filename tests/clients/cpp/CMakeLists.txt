# The C++ client library: the request stream of an episode, streaming it to
# a real in-process server, and the replay and load commands end to end.
ww_test(episode_requests_test episode_requests_test.cc LIBS wentwrong_client)

// clients/cpp/episode_requests.cc: to come.

// clients/cpp/episode_client.cc: to come.

# The C++ client library: stream recorded episodes to wentwrongd and collect
# the answers (resumed on another target when a stream breaks); the
# asynchronous load generator behind `wentwrong load`.
add_library(wentwrong_client
  episode_client.cc
  episode_requests.cc
  load_generator.cc
  load_generator_mix.cc
  resilient_stream.cc)
target_link_libraries(wentwrong_client
  PUBLIC wentwrong_service_proto wentwrong_data gRPC::grpc++ absl::status
         absl::statusor
  PRIVATE absl::strings absl::str_format Threads::Threads)

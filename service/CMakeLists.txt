# wentwrongd: sessions (protobuf only), the gRPC and HTTP server around them,
# and the thin main.cc.
find_package(prometheus-cpp CONFIG REQUIRED)
add_subdirectory(security)
add_subdirectory(store)

# Sessions and the model sets they serve: no gRPC, so Identify, the stream
# and the HTTP endpoint share one implementation.
add_library(wentwrong_session
  serving_models.cc
  session.cc
  session_identify.cc
  session_validate.cc
  identify_request.cc)
target_link_libraries(wentwrong_session
  PUBLIC wentwrong_proto wentwrong_model wentwrong_features wentwrong_detect
         wentwrong_evidence wentwrong_identify_base wentwrong_fusion absl::status
         absl::statusor
  PRIVATE absl::strings absl::str_format)
target_compile_options(wentwrong_session PRIVATE -Wno-maybe-uninitialized)

# Limits against abuse per connection and per token (concurrent streams,
# messages per second, bytes per message): no gRPC, the server keys them.
add_library(wentwrong_limits security/limits.cc)
target_link_libraries(wentwrong_limits
  PUBLIC absl::status absl::statusor
  PRIVATE absl::str_format)

# The server: gRPC service and stream reactor, HTTP endpoints, metrics,
# model reloads and draining. Debian builds cpp-httplib as a library; its
# pkg-config file carries the feature macros its header must see.
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(nlohmann_json 3 REQUIRED)
# OpenSSL: the HTTPS connections' own non-blocking reads and writes
# (http_transport.cc), on httplib's SSL_CTX.
find_package(OpenSSL REQUIRED)
# The HTTP connections (deadlines, byte limits, keep-alive) under httplib,
# without the service: tests/service/http_connection_test.cc.
add_library(wentwrong_http_connection http_connection.cc http_transport.cc)
target_link_libraries(wentwrong_http_connection
  PUBLIC PkgConfig::HTTPLIB
  PRIVATE OpenSSL::SSL Threads::Threads)
add_library(wentwrong_server
  episode_feed.cc
  episode_recording.cc
  grpc_service.cc
  http_history_params.cc
  http_request_checks.cc
  http_server.cc
  metrics.cc
  server.cc
  service_core.cc
  status_codes.cc
  stream_reactor.cc
  work_pool.cc)
target_link_libraries(wentwrong_server
  PUBLIC wentwrong_session wentwrong_service_proto wentwrong_security
         wentwrong_store gRPC::grpc++ prometheus-cpp::core PkgConfig::HTTPLIB
  PRIVATE gRPC::grpc++_reflection absl::strings absl::str_format
          nlohmann_json::nlohmann_json Threads::Threads)
target_link_libraries(wentwrong_server PUBLIC wentwrong_http_connection)
target_link_libraries(wentwrong_server PUBLIC wentwrong_limits)

# --adapt-online: feedback adapts a copy of crf-arow (online_adapter.h).
add_library(wentwrong_online_adapter online_adapter.cc)
target_link_libraries(wentwrong_online_adapter
  PUBLIC wentwrong_session wentwrong_store
  PRIVATE wentwrong_train wentwrong_crf wentwrong_model absl::strings
          absl::str_format nlohmann_json::nlohmann_json Threads::Threads)
target_link_libraries(wentwrong_server PUBLIC wentwrong_online_adapter)

add_executable(wentwrongd main.cc)
target_link_libraries(wentwrongd PRIVATE wentwrong_server wentwrong_flags)

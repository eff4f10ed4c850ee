# Service tests: sessions directly, the server through an in-process channel.
# Mirrors the source tree; each folder lists its own tests.

# The shared fixture: a small model set trained once per test process.
add_library(wentwrong_test_models test_models.cc)
target_link_libraries(wentwrong_test_models
  PUBLIC wentwrong_session wentwrong_data
  PRIVATE wentwrong_sim wentwrong_train wentwrong_engines wentwrong_model
          wentwrong_detect)

ww_test(session_test session_test.cc LIBS wentwrong_test_models)
ww_test(session_identify_test session_identify_test.cc LIBS wentwrong_test_models)
# Client strings: limits, bounded echoes, bounded memory, bounded answers.
ww_test(session_limits_test session_limits_test.cc LIBS wentwrong_test_models)
ww_test(identify_test identify_test.cc LIBS wentwrong_test_models
        wentwrong_features wentwrong_identify_base wentwrong_train
        wentwrong_model wentwrong_engines)
# Raw samples in sessions: simulated episodes' raw streams.
add_library(wentwrong_raw_test_util raw_test_util.cc)
target_link_libraries(wentwrong_raw_test_util
  PUBLIC wentwrong_data wentwrong_proto
  PRIVATE wentwrong_sim wentwrong_client)
ww_test(raw_session_test raw_session_test.cc LIBS wentwrong_test_models
        wentwrong_raw_test_util)
ww_test(raw_batch_test raw_batch_test.cc LIBS wentwrong_server_test_util
        wentwrong_raw_test_util wentwrong_client)
ww_test(serving_models_test serving_models_test.cc LIBS wentwrong_test_models
        wentwrong_model_files)

# Limits per connection and per token, on a clock the test moves.
ww_test(limits_test limits_test.cc LIBS wentwrong_limits absl::strings)
# The same through the server over TCP (gRPC and HTTP).
ww_test(limits_server_test limits_server_test.cc LIBS wentwrong_server_test_util)
# Per-token limits from a tokens file.
ww_test(limits_tokens_test limits_tokens_test.cc LIBS wentwrong_server_test_util)

# Sessions, the registry and the metrics shared by threads (no gRPC in
# between, so that ThreadSanitizer sees every synchronisation).
ww_test(concurrency_test concurrency_test.cc LIBS wentwrong_test_models
        wentwrong_server wentwrong_model_files)

# The pool that runs the streams' Start, End and detection identification.
ww_test(work_pool_test work_pool_test.cc LIBS wentwrong_server)

# The server: gRPC through an in-process channel, HTTP on a free port, and
# the real wentwrongd.
add_library(wentwrong_server_test_util server_test_util.cc)
target_link_libraries(wentwrong_server_test_util
  PUBLIC wentwrong_server wentwrong_test_models GTest::gtest)
foreach(name grpc_service stream_errors stream_protocol parallel_streams http server_metrics drain
        drain_streams connection_age resume recording history_summary
        wentwrongd)
  ww_test(${name}_test ${name}_test.cc LIBS wentwrong_server_test_util)
endforeach()
add_dependencies(wentwrongd_test wentwrongd)
# --adapt-online against a real server, store and model folder.
ww_test(adapt_online_test adapt_online_test.cc LIBS wentwrong_server_test_util
        wentwrong_train wentwrong_model)
target_link_libraries(server_metrics_test PRIVATE wentwrong_raw_test_util)
target_link_libraries(resume_test PRIVATE wentwrong_model_files)
target_link_libraries(connection_age_test PRIVATE wentwrong_client)
# HTTP over raw sockets: bounded bodies, deadlines, probes under abuse.
add_library(wentwrong_raw_http raw_http.cc)
target_link_libraries(wentwrong_raw_http PRIVATE absl::strings absl::str_format)
ww_test(http_connection_test http_connection_test.cc LIBS
        wentwrong_http_connection wentwrong_raw_http)
foreach(name http_bodies http_starvation)
  ww_test(${name}_test ${name}_test.cc LIBS wentwrong_server_test_util
          wentwrong_raw_http)
endforeach()
ww_test(generic_stream_test generic_stream_test.cc LIBS wentwrong_server_test_util
        wentwrong_data wentwrong_train wentwrong_model_files wentwrong_engines)

# The dashboard's episode feed: real sessions, watchers on threads.
find_package(nlohmann_json 3 REQUIRED)
ww_test(episode_feed_test episode_feed_test.cc LIBS wentwrong_test_models
        wentwrong_server nlohmann_json::nlohmann_json)
ww_test(dashboard_http_test dashboard_http_test.cc LIBS wentwrong_server_test_util
        nlohmann_json::nlohmann_json absl::strings)

# Security: the tokens file and TLS files alone; then servers with TLS,
# mutual TLS, tokens and a metrics port, on certificates the tests make.
find_package(OpenSSL REQUIRED)
add_library(wentwrong_security_test_certs security_test_certs.cc)
target_link_libraries(wentwrong_security_test_certs PRIVATE OpenSSL::Crypto)
ww_test(security_tokens_test security_tokens_test.cc
        LIBS wentwrong_security wentwrong_security_test_certs wentwrong_proto)
foreach(name security_auth security_tls security_wentwrongd)
  ww_test(${name}_test ${name}_test.cc LIBS wentwrong_server_test_util
          wentwrong_security_test_certs wentwrong_client)
endforeach()
add_dependencies(security_wentwrongd_test wentwrongd wentwrong)

# The episode store: SQLite files and a real PostgreSQL server per program.
add_subdirectory(store)

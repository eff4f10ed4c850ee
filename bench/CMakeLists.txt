# Benchmarks: plain programs printing their figures (see docs/performance.md).

# LSTM training and inference speed on data of the default data set's size.
add_executable(lstm_train_bench lstm_train_bench.cc)
target_link_libraries(lstm_train_bench PRIVATE wentwrong_lstm)
# GCC 12 reports a false maybe-uninitialized inside Eigen's AVX-512 packing.
target_compile_options(lstm_train_bench PRIVATE -Wno-maybe-uninitialized)
# The LSTM on a manipulation data set (simulated by default): one 80/20 split.
add_executable(lstm_data_bench lstm_data_bench.cc)
target_link_libraries(lstm_data_bench
  PRIVATE wentwrong_lstm wentwrong_sim wentwrong_data wentwrong_features)
target_compile_options(lstm_data_bench PRIVATE -Wno-maybe-uninitialized)

# CRF: one objective-and-gradient pass and one AROW epoch, per step.
add_executable(crf_objective_bench crf_objective_bench.cc)
target_link_libraries(crf_objective_bench
  PRIVATE wentwrong_crf wentwrong_features wentwrong_data absl::strings)

# Serving cost per step: EngineState::Step of every engine of a model set,
# a whole Session step, and the identification at End.
add_executable(engine_step_bench engine_step_bench.cc)
target_link_libraries(engine_step_bench
  PRIVATE wentwrong_session wentwrong_engines wentwrong_data wentwrong_features)
target_compile_options(engine_step_bench PRIVATE -Wno-maybe-uninitialized)

# The sound path: seconds of 16 kHz audio per CPU second through SoundStream
# and a trained SVM.
add_executable(sound_bench sound_bench.cc)
target_link_libraries(sound_bench PRIVATE wentwrong_fusion wentwrong_sim_sound)

# The dashboard's cost per session step: unwatched and watched.
add_executable(episode_feed_bench episode_feed_bench.cc)
target_link_libraries(episode_feed_bench
  PRIVATE wentwrong_server wentwrong_data wentwrong_model)
target_compile_options(episode_feed_bench PRIVATE -Wno-maybe-uninitialized)

# The raw path per second of robot time: RawFusion alone and a whole
# session (fusion and every engine's step) on a simulated episode's raw
# streams with a trained sound classifier.
add_executable(raw_path_bench raw_path_bench.cc)
target_link_libraries(raw_path_bench
  PRIVATE wentwrong_session wentwrong_client wentwrong_sim_sound
          wentwrong_engines wentwrong_data)
target_compile_options(raw_path_bench PRIVATE -Wno-maybe-uninitialized)

# The limits' cost per message: Lease::Charge with 1 and 2 threads.
add_executable(limits_bench limits_bench.cc)
target_link_libraries(limits_bench PRIVATE wentwrong_limits absl::strings)

# The transport's limit for StreamEpisode: a callback server of the same
# method answering every observation with a fixed StepResult of wentwrongd's
# size, no session (scripts/bench_serving.sh drives it beside wentwrongd).
add_executable(stream_echo_server stream_echo_server.cc)
target_link_libraries(stream_echo_server
  PRIVATE wentwrong_service_proto absl::strings)

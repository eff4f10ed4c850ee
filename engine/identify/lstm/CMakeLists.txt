# The LSTM engine: network kernels (templated, header-only), the trainer and
# the Engine behind the registry's "lstm" entry.
add_library(wentwrong_lstm
  lstm_engine.cc
  lstm_trainer.cc
  worker_pool.cc)
target_link_libraries(wentwrong_lstm
  PUBLIC wentwrong_identify_base wentwrong_core wentwrong_proto
         absl::status absl::statusor
  PRIVATE absl::strings Threads::Threads)
# GCC 12 reports a false maybe-uninitialized inside Eigen's AVX-512 packing
# (an intrinsic's deliberately undefined operand).
target_compile_options(wentwrong_lstm PRIVATE -Wno-maybe-uninitialized)

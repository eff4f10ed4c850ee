# The LSTM engine. lstm_torch_test reads fixtures/torch_reference.json, made
# by scripts/make_lstm_fixtures.py with PyTorch (see that script to rerun it).
ww_test(lstm_gradient_test lstm_gradient_test.cc LIBS wentwrong_lstm)
ww_test(lstm_torch_test lstm_torch_test.cc LIBS wentwrong_lstm)
ww_test(lstm_engine_test lstm_engine_test.cc LIBS wentwrong_lstm)
ww_test(lstm_worker_pool_test worker_pool_test.cc LIBS wentwrong_lstm)
# GCC 12 reports a false maybe-uninitialized inside Eigen's AVX-512 packing.
foreach(t lstm_gradient_test lstm_torch_test lstm_engine_test)
  target_compile_options(${t} PRIVATE -Wno-maybe-uninitialized)
endforeach()

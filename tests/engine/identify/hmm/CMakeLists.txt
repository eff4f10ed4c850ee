ww_test(hmm_model_test hmm_model_test.cc LIBS wentwrong_hmm)
ww_test(hmm_engine_test hmm_engine_test.cc LIBS wentwrong_hmm)
# GCC 12's false maybe-uninitialized warning in Eigen's AVX-512 code (see
# engine/identify/hmm/CMakeLists.txt).
target_compile_options(hmm_model_test PRIVATE -Wno-maybe-uninitialized)
target_compile_options(hmm_engine_test PRIVATE -Wno-maybe-uninitialized)

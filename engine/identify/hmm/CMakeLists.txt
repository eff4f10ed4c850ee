# The HMM engine: one two-state HMM per anomaly class (hmm_model), the set of
# models with selection and online filtering (hmm_set), its hyper-parameters
# (hmm_params) and the Engine and registry entry (hmm_engine).
add_library(wentwrong_hmm
  hmm_model.cc
  hmm_fit.cc
  hmm_params.cc
  hmm_set.cc
  hmm_bundle.cc
  hmm_train.cc
  hmm_engine.cc)
target_link_libraries(wentwrong_hmm
  PUBLIC wentwrong_identify_base wentwrong_core wentwrong_proto
         absl::status absl::statusor
  PRIVATE absl::strings)
# GCC 12 reports Eigen's AVX-512 reductions (predux) as maybe-uninitialized
# under -march=native: a known false positive of that compiler.
target_compile_options(wentwrong_hmm PRIVATE -Wno-maybe-uninitialized)

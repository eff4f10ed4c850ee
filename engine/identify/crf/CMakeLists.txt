# The linear-chain CRF engines crf-lbfgs and crf-arow.
find_path(LBFGS_INCLUDE_DIR lbfgs.h REQUIRED)
find_library(LBFGS_LIBRARY lbfgs REQUIRED)

add_library(wentwrong_crf
  crf_features.cc
  crf_model.cc
  crf_objective.cc
  crf_lbfgs_trainer.cc
  crf_arow_trainer.cc
  crf_engine.cc
  crf_kinds.cc
  crf_export.cc)
target_include_directories(wentwrong_crf SYSTEM PRIVATE ${LBFGS_INCLUDE_DIR})
target_link_libraries(wentwrong_crf
  PUBLIC wentwrong_identify_base absl::status absl::statusor
  PRIVATE ${LBFGS_LIBRARY} absl::strings Threads::Threads)

# Value types and status helpers, header-only.
add_library(wentwrong_core INTERFACE)
target_link_libraries(wentwrong_core INTERFACE Eigen3::Eigen absl::status absl::statusor)

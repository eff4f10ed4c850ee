# Below engine/, service/ and clients/: needs only Abseil.
add_library(wentwrong_flags flags.cc)
target_link_libraries(wentwrong_flags PUBLIC absl::status absl::strings absl::str_format)

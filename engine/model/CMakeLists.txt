# Bundle files and model set folders (no engine code: usable by any tool).
find_package(nlohmann_json 3 REQUIRED)
add_library(wentwrong_model_files bundle_file.cc clock.cc model_set.cc)
target_link_libraries(wentwrong_model_files
  PUBLIC wentwrong_core wentwrong_proto absl::status absl::statusor
  PRIVATE absl::strings nlohmann_json::nlohmann_json)

# Model sets loaded into engines through the registry.
add_library(wentwrong_model loader.cc)
target_link_libraries(wentwrong_model
  PUBLIC wentwrong_model_files wentwrong_identify_base
  PRIVATE wentwrong_engines absl::strings)

cmake_minimum_required(VERSION 3.25)
project(wentwrong VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

# Code generation for the build machine's CPU. The engines' inner loops are
# written for the compiler to vectorise; a portable build (a container image
# meant for other machines) sets -DWENTWRONG_ARCH=x86-64-v2 or "".
set(WENTWRONG_ARCH "native" CACHE STRING "value for -march (empty: compiler default)")
option(WENTWRONG_WERROR "treat warnings as errors" ON)
option(WENTWRONG_SANITIZE "build with AddressSanitizer and UBSan" OFF)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(WENTWRONG_WERROR)
  add_compile_options(-Werror)
endif()
if(WENTWRONG_ARCH)
  add_compile_options(-march=${WENTWRONG_ARCH})
endif()
if(WENTWRONG_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Protobuf REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED core imgproc imgcodecs)
find_package(Threads REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)

# Generated code is not ours to warn about.
add_library(wentwrong_proto
  proto/wentwrong/v1/observation.proto
  proto/wentwrong/v1/dataset.proto
  proto/wentwrong/v1/model.proto)
target_link_libraries(wentwrong_proto PUBLIC protobuf::libprotobuf)
target_include_directories(wentwrong_proto SYSTEM PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/proto)
target_compile_options(wentwrong_proto PRIVATE -Wno-error)
protobuf_generate(TARGET wentwrong_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}/proto
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR}/proto)

# Every library includes from the source root: #include "engine/core/types.h".
include_directories(${CMAKE_CURRENT_SOURCE_DIR})

add_subdirectory(engine)
add_subdirectory(sim)
add_subdirectory(clients/cli)

enable_testing()
include(GoogleTest)
# ww_test(<name> <source>... LIBS <lib>...): one test executable, discovered
# by ctest test by test.
function(ww_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main GTest::gmock)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    PROPERTIES ENVIRONMENT "WENTWRONG_SOURCE_DIR=${PROJECT_SOURCE_DIR};WENTWRONG_BIN_DIR=${CMAKE_BINARY_DIR}/bin"
    DISCOVERY_TIMEOUT 60)
endfunction()
add_subdirectory(tests)
add_subdirectory(bench)

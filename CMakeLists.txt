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
# OFF: no tests and no benchmarks (nor GoogleTest and Google Benchmark to
# find): what a build of the programs alone needs, as the container image's.
option(WENTWRONG_BUILD_TESTS "build the tests and the benchmarks" ON)
# WENTWRONG_SANITIZE (ASan, UBSan and, with clang, libFuzzer's
# instrumentation and fuzz/), WENTWRONG_TSAN, WENTWRONG_FUZZ.
include(cmake/Sanitizers.cmake)

add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(WENTWRONG_WERROR)
  add_compile_options(-Werror)
  # GCC 12's flow warnings about Eigen's vectorised code depend on the CPU
  # that -march=native picks (AVX on one machine, SSE on another), and are
  # known to be false there: they stay warnings, so that a build on a CPU
  # nobody has built on yet does not fail.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-error=array-bounds -Wno-error=stringop-overflow
                        -Wno-error=stringop-overread)
  endif()
endif()
if(WENTWRONG_ARCH)
  add_compile_options(-march=${WENTWRONG_ARCH})
endif()

find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(absl CONFIG REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED core imgproc imgcodecs ml)
find_package(Threads REQUIRED)
if(WENTWRONG_BUILD_TESTS)
  find_package(GTest REQUIRED)
  find_package(benchmark REQUIRED)
endif()

# Protobuf code generation: proto/wentwrong/v1/<name>.proto becomes
# <build>/proto/wentwrong/v1/<name>.pb.{h,cc}, included as
# "wentwrong/v1/<name>.pb.h". The data-only messages are one library
# (wentwrong_proto, used by engine/ which never links gRPC); the service and
# its gRPC stubs (<name>.grpc.pb.{h,cc}) are another (wentwrong_service_proto).
set(WENTWRONG_PROTO_DIR ${CMAKE_CURRENT_SOURCE_DIR}/proto)
set(WENTWRONG_PROTO_OUT ${CMAKE_CURRENT_BINARY_DIR}/proto)
set(WENTWRONG_PROTOS observation raw dataset model service)
set(WENTWRONG_GRPC_PROTOS service)
set(proto_files "")
set(proto_generated "")
foreach(name ${WENTWRONG_PROTOS})
  list(APPEND proto_files ${WENTWRONG_PROTO_DIR}/wentwrong/v1/${name}.proto)
  list(APPEND proto_generated
    ${WENTWRONG_PROTO_OUT}/wentwrong/v1/${name}.pb.cc
    ${WENTWRONG_PROTO_OUT}/wentwrong/v1/${name}.pb.h)
endforeach()
set(grpc_files "")
set(grpc_generated "")
foreach(name ${WENTWRONG_GRPC_PROTOS})
  list(APPEND grpc_files ${WENTWRONG_PROTO_DIR}/wentwrong/v1/${name}.proto)
  list(APPEND grpc_generated
    ${WENTWRONG_PROTO_OUT}/wentwrong/v1/${name}.grpc.pb.cc
    ${WENTWRONG_PROTO_OUT}/wentwrong/v1/${name}.grpc.pb.h)
endforeach()
file(MAKE_DIRECTORY ${WENTWRONG_PROTO_OUT})
add_custom_command(
  OUTPUT ${proto_generated}
  COMMAND protobuf::protoc -I ${WENTWRONG_PROTO_DIR} --cpp_out=${WENTWRONG_PROTO_OUT} ${proto_files}
  DEPENDS ${proto_files} protobuf::protoc
  COMMENT "Generating C++ from proto/wentwrong/v1/*.proto")
add_custom_command(
  OUTPUT ${grpc_generated}
  COMMAND protobuf::protoc -I ${WENTWRONG_PROTO_DIR} --grpc_out=${WENTWRONG_PROTO_OUT}
    --plugin=protoc-gen-grpc=$<TARGET_FILE:gRPC::grpc_cpp_plugin> ${grpc_files}
  DEPENDS ${grpc_files} protobuf::protoc gRPC::grpc_cpp_plugin
  COMMENT "Generating gRPC C++ stubs from proto/wentwrong/v1/service.proto")
add_library(wentwrong_proto ${proto_generated})
target_link_libraries(wentwrong_proto PUBLIC protobuf::libprotobuf)
target_include_directories(wentwrong_proto SYSTEM PUBLIC ${WENTWRONG_PROTO_OUT})
add_library(wentwrong_service_proto ${grpc_generated})
target_link_libraries(wentwrong_service_proto PUBLIC wentwrong_proto gRPC::grpc++)
# Generated code is not ours to warn about.
target_compile_options(wentwrong_proto PRIVATE -w)
target_compile_options(wentwrong_service_proto PRIVATE -w)

# Every library includes from the source root: #include "engine/core/types.h".
include_directories(${CMAKE_CURRENT_SOURCE_DIR})

add_subdirectory(common)
add_subdirectory(engine)
add_subdirectory(sim)
add_subdirectory(service)
add_subdirectory(clients/cpp)
# The ROS bridge's core always; its ROS 1 node and the rosbag commands when
# Debian's ROS 1 packages are found (WENTWRONG_ROS_FOUND; docs/ros.md).
add_subdirectory(clients/ros)
add_subdirectory(clients/cli)

enable_testing()
include(GoogleTest)
# ww_test(<name> <source>... LIBS <lib>...): one test executable, discovered
# by ctest test by test. Tests run in their source folder with
# WENTWRONG_SOURCE_DIR set; they find the binaries in bin/ beside their own
# tests/ folder unless WENTWRONG_BIN_DIR says otherwise. (One variable only:
# gtest_discover_tests splits a list of environment entries.)
function(ww_test name)
  cmake_parse_arguments(ARG "" "" "LIBS" ${ARGN})
  add_executable(${name} ${ARG_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main GTest::gmock)
  # Empty but in a sanitizer build (cmake/Sanitizers.cmake).
  target_compile_options(${name} PRIVATE ${WENTWRONG_TEST_COMPILE_OPTIONS})
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/tests)
  gtest_discover_tests(${name}
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}
    PROPERTIES ENVIRONMENT "WENTWRONG_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
    DISCOVERY_TIMEOUT 60)
endfunction()
if(WENTWRONG_BUILD_TESTS)
  add_subdirectory(tests)
  # A sanitizer build leaves the benchmarks out of `all` (no test runs them).
  if(WENTWRONG_SANITIZER_BUILD)
    add_subdirectory(bench EXCLUDE_FROM_ALL)
  else()
    add_subdirectory(bench)
  endif()
endif()
# Its own binary folder: <build>/dashboard/ holds only the page served.
add_subdirectory(dashboard dashboard-cmake)
if(WENTWRONG_FUZZ_TARGETS)
  add_subdirectory(fuzz)
endif()

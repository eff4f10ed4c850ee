# The sanitizer builds (docs/reliability.md, "Sanitizers"). At most one of
#   WENTWRONG_SANITIZE  AddressSanitizer and UBSan over every target. With
#                       clang, every target is also instrumented for libFuzzer
#                       (-fsanitize=fuzzer-no-link) and the fuzz targets in
#                       fuzz/ are built, so one build gives both the ASan test
#                       suite (`make test-asan`) and the fuzzers (`make fuzz`).
#   WENTWRONG_TSAN      ThreadSanitizer over every target (`make test-tsan`).
#   WENTWRONG_FUZZ      the same as WENTWRONG_SANITIZE, but clang is required
#                       (the fuzz targets cannot be built without it).
# A sanitizer build compiles with WENTWRONG_SANITIZER_OPT after the build
# type's flags (so it wins over them), leaves the benchmarks out of `all`
# and turns -Werror off (GCC 12 warns falsely inside Eigen under ASan).
option(WENTWRONG_SANITIZE "build with AddressSanitizer and UBSan (with clang: and libFuzzer's instrumentation, and fuzz/)" OFF)
option(WENTWRONG_TSAN "build with ThreadSanitizer" OFF)
option(WENTWRONG_FUZZ "WENTWRONG_SANITIZE, requiring clang" OFF)
# The ROS 1 node and the rosbag commands (clients/ros/, docs/ros.md) are
# left out of the sanitizer builds: Debian's roscpp, rosbag, Boost and
# log4cxx are not instrumented (roscpp's own threads would be ThreadSanitizer
# reports we can only suppress), and the ROS-free core that does the parsing
# is built and tested there all the same.
option(WENTWRONG_ROS "build the ROS 1 bridge node and the rosbag commands when ROS 1 is found" ON)

if(WENTWRONG_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "WENTWRONG_FUZZ needs clang (-DCMAKE_CXX_COMPILER=clang++)")
  endif()
  set(WENTWRONG_SANITIZE ON)
endif()
if(WENTWRONG_SANITIZE AND WENTWRONG_TSAN)
  message(FATAL_ERROR "WENTWRONG_SANITIZE (or WENTWRONG_FUZZ) and WENTWRONG_TSAN exclude each other")
endif()

set(WENTWRONG_SANITIZER_BUILD OFF)
set(WENTWRONG_TEST_COMPILE_OPTIONS "")
if(WENTWRONG_SANITIZE OR WENTWRONG_TSAN)
  set(WENTWRONG_SANITIZER_BUILD ON)
  set(WENTWRONG_ROS OFF)
  # -O1 keeps the sanitizers' reports exact and compiles fast; line tables
  # are all that the reports' stack traces need.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    set(default_opt "-O1;-gline-tables-only")
  else()
    set(default_opt "-O1;-g1")
  endif()
  set(WENTWRONG_SANITIZER_OPT "${default_opt}" CACHE STRING
      "optimisation and debug flags of a sanitizer build (a list)")
  add_compile_options(${WENTWRONG_SANITIZER_OPT} -fno-omit-frame-pointer)
  set(WENTWRONG_WERROR OFF)
  # The test programs' own sources (ww_test) at -O0: half the compile time
  # of -O1 under the sanitizers, and the tests spend their time in the
  # libraries, which keep WENTWRONG_SANITIZER_OPT. (clang: the GCC-only
  # -Wno-maybe-uninitialized of some targets is not warned about.)
  set(WENTWRONG_SANITIZER_TEST_OPT "-O0" CACHE STRING
      "optimisation flags of the test programs' own sources in a sanitizer build")
  set(WENTWRONG_TEST_COMPILE_OPTIONS ${WENTWRONG_SANITIZER_TEST_OPT})
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    list(APPEND WENTWRONG_TEST_COMPILE_OPTIONS -Wno-unknown-warning-option)
  endif()
endif()

# libFuzzer's instrumentation needs clang; with GCC a WENTWRONG_SANITIZE
# build is ASan and UBSan alone, without fuzz/.
set(WENTWRONG_FUZZ_TARGETS OFF)
if(WENTWRONG_SANITIZE)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    set(WENTWRONG_FUZZ_TARGETS ON)
    add_compile_options(-fsanitize=fuzzer-no-link,address,undefined)
  else()
    add_compile_options(-fsanitize=address,undefined)
  endif()
  add_link_options(-fsanitize=address,undefined)
endif()
if(WENTWRONG_TSAN)
  add_compile_options(-fsanitize=thread)
  add_link_options(-fsanitize=thread)
endif()
# Debian's GCC links with --as-needed and clang does not: without it a
# clang build's programs name libraries they do not use (OpenCV's imgcodecs
# and imgproc in wentwrongd), which the container test's check of the
# runtime packages would rightly refuse.
if(WENTWRONG_SANITIZER_BUILD AND CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  add_link_options(-Wl,--as-needed)
endif()

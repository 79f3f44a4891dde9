# recon: offline batch RGB-D(+IMU) reconstruction pipeline.
cmake_minimum_required(VERSION 3.25)
project(recon VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(RECON_BUILD_TESTS "Build the GoogleTest suites" ON)
option(RECON_BUILD_BENCHMARKS "Build the Google Benchmark programs" ON)

find_program(RECON_CCACHE ccache)
if(RECON_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${RECON_CCACHE})
endif()
find_program(RECON_LLD ld.lld)
if(RECON_LLD)
  add_link_options(-fuse-ld=lld)
endif()

# ---- fuzzing (tests/fuzz, scripts/fuzz) -----------------------------------------------------------
# RECON_FUZZ=ON (clang only): every target also gets libFuzzer's coverage instrumentation
# (-fsanitize=fuzzer-no-link), so the parsers' own branches guide the fuzzer; the harnesses alone link
# libFuzzer. Implies RECON_SANITIZE=address,undefined when that is empty, so that a memory or
# undefined-behaviour error is a crash. The same build folder (build-asan) serves the ASan + UBSan test
# run: a test executable links the sanitizers' runtime, which has the coverage hooks.
option(RECON_FUZZ "Build the libFuzzer harnesses of tests/fuzz (needs clang)" OFF)
if(RECON_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "RECON_FUZZ=ON needs clang: configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  if(NOT RECON_SANITIZE)
    set(RECON_SANITIZE "address,undefined" CACHE STRING "" FORCE)
  endif()
  if(NOT RECON_SANITIZE MATCHES "address")
    message(FATAL_ERROR "RECON_FUZZ=ON runs under ASan: RECON_SANITIZE=${RECON_SANITIZE} lacks address")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# ---- sanitizers (scripts/test --sanitize) --------------------------------------------------------
# RECON_SANITIZE: a comma list for -fsanitize= (address,undefined or thread), compiled into and linked
# with every target of the project (the third-party libraries stay uninstrumented; see
# tests/sanitizers/ for the reports they cause). Undefined behaviour aborts instead of printing and
# going on, so a test that hits it fails. Use it in a build folder of its own, with RelWithDebInfo
# (scripts/setup --sanitize: -O2 -g1, line tables only: all a report's stack needs, and quicker to
# compile and link than full debug information).
set(RECON_SANITIZE "" CACHE STRING "sanitizers for -fsanitize= (address,undefined or thread); empty: none")
if(RECON_SANITIZE)
  if(RECON_SANITIZE MATCHES "thread" AND RECON_SANITIZE MATCHES "address|leak")
    message(FATAL_ERROR "RECON_SANITIZE=${RECON_SANITIZE}: thread cannot be combined with address or leak")
  endif()
  add_compile_options(-fsanitize=${RECON_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${RECON_SANITIZE})
  if(RECON_SANITIZE MATCHES "thread")
    # RunContext::ParallelFor on std::threads instead of oneTBB (pipeline/stage/context.cc).
    add_compile_definitions(RECON_PLAIN_THREADS=1)
  endif()
  if(RECON_SANITIZE MATCHES "undefined")
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
  message(STATUS "recon: sanitizers ${RECON_SANITIZE}")
endif()
# ---- end sanitizers ------------------------------------------------------------------------------

# Debian's PCL drags VTK in through its config file; we use none of PCL's VTK parts.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK ON)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d)
find_package(OpenEXR REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(CLI11 REQUIRED)
find_package(TBB REQUIRED)
find_package(Threads REQUIRED)
find_package(PCL 1.13 REQUIRED COMPONENTS common kdtree search features filters)
find_package(zstd REQUIRED)
# recon_find_c_library(TARGET HEADER LIBRARY): an interface target for a C library without a CMake
# config of its own (a header and a library found in the system paths).
function(recon_find_c_library target header library)
  string(TOUPPER ${library} var)
  find_path(${var}_INCLUDE_DIR ${header} REQUIRED)
  find_library(${var}_LIBRARY ${library} REQUIRED)
  add_library(${target} INTERFACE)
  target_include_directories(${target} INTERFACE ${${var}_INCLUDE_DIR})
  target_link_libraries(${target} INTERFACE ${${var}_LIBRARY})
endfunction()
recon_find_c_library(recon_xxhash xxhash.h xxhash)
# PNG and JPEG directly (OpenCV's imgcodecs brings GDAL and ~110 libraries into every process start;
# only the tests still link it, to compare against).
find_package(PNG REQUIRED)
recon_find_c_library(recon_turbojpeg turbojpeg.h turbojpeg)

# Warnings apply to our own targets only (never global flags, never ISA flags: see DESIGN.md).
set(RECON_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wno-unused-parameter)

# recon_add_module(NAME SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
# One static library per module; the repository root is the include root, so headers are
# included as "pipeline/core/log.h" or "stages/decode/decode.h".
function(recon_add_module name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(${name} PRIVATE ${RECON_WARNINGS})
  target_link_libraries(${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
endfunction()

# recon_add_test(NAME SOURCES ... DEPS ... [LABELS ...]): one GoogleTest executable per area. Tests find the
# sources and the recon binary through tests/support (compiled-in paths, overridable by environment).
# LABELS adds CTest labels to every test of the executable: "fast" (unit tests that run in seconds,
# no pipeline run: `scripts/test --sanitize address,undefined` runs them), "concurrency" (the cache's
# concurrent writers and killed runs: `scripts/test --sanitize thread`).
function(recon_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;LABELS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${RECON_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} recon_test_support GTest::gtest_main)
  if(ARG_LABELS)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${ARG_LABELS}")
    foreach(label ${ARG_LABELS})
      set_property(GLOBAL APPEND PROPERTY RECON_TESTS_LABELLED_${label} ${name})
    endforeach()
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endif()
endfunction()

# Tests on the real data beside the checkout (../shared: fr3/teddy, the independent evaluator
# trajeval.py). A clone on its own has no ../shared: those tests are then not registered at all, and
# the rest of the suite needs nothing outside the repository. Registered ones carry the CTest label
# "shared" (`ctest -L shared`); .ci/run requires that they were registered and ran.
set(RECON_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "shared data beside the checkout (data/, tools/)")
get_filename_component(RECON_SHARED_DIR_ABSOLUTE "${RECON_SHARED_DIR}" ABSOLUTE)
if(EXISTS "${RECON_SHARED_DIR_ABSOLUTE}/data/rgbd_dataset_freiburg3_teddy_200frames/rgb.txt" AND
   EXISTS "${RECON_SHARED_DIR_ABSOLUTE}/tools/trajeval.py")
  set(RECON_HAVE_SHARED ON)
else()
  set(RECON_HAVE_SHARED OFF)
endif()

# recon_add_shared_test(NAME SOURCES ... DEPS ...): a GoogleTest executable of tests that read
# ../shared, built and registered (label "shared") only when it is there.
function(recon_add_shared_test name)
  if(NOT RECON_HAVE_SHARED)
    return()
  endif()
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${RECON_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} recon_test_support GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS shared)
endfunction()

add_subdirectory(pipeline)
add_subdirectory(stages)
add_subdirectory(pipeline/cli)

if(RECON_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  message(STATUS "recon: tests on ../shared (label shared): ${RECON_HAVE_SHARED} (${RECON_SHARED_DIR_ABSOLUTE})")
  add_subdirectory(tests)
  # recon_tests_fast, recon_tests_concurrency: build just the executables of the tests with that label
  # (what `scripts/test --sanitize` builds before `ctest -L LABEL`).
  foreach(label fast concurrency)
    get_property(label_tests GLOBAL PROPERTY RECON_TESTS_LABELLED_${label})
    add_custom_target(recon_tests_${label} DEPENDS ${label_tests})
  endforeach()
endif()
# A fuzz build without the tests: the harnesses alone (with the tests, tests/CMakeLists.txt adds them).
if(RECON_FUZZ AND NOT RECON_BUILD_TESTS)
  add_subdirectory(tests/fuzz)
endif()

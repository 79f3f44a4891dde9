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

# recon_add_test(NAME SOURCES ... DEPS ...): one GoogleTest executable per area. Tests find the
# sources and the recon binary through tests/support (compiled-in paths, overridable by environment).
function(recon_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${RECON_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} recon_test_support GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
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
endif()

find_package(GTest REQUIRED)
include(GoogleTest)
find_package(Python3 REQUIRED COMPONENTS Interpreter)

# Scenes shared by the team (../shared/scenes beside the checkout), overridable for the GPU machine.
# Tests that need them skip themselves, naming the path, when they are missing (support/test_util.h).
set(CUTRACE_SCENES_DIR "${PROJECT_SOURCE_DIR}/../shared/scenes" CACHE PATH "Folder with the shared scenes")

# ---- the test support library (tests/support): inputs (test data, shared scenes), oracle rays, the
# brute-force reference and mismatch counting; used by the unit, GPU and verify suites.
add_library(cutrace_test_support STATIC support/test_util.cpp support/oracle_rays.cpp support/reference.cpp)
target_include_directories(cutrace_test_support PUBLIC support)
target_link_libraries(cutrace_test_support PUBLIC cutrace_lib GTest::gtest)
target_compile_definitions(cutrace_test_support PUBLIC
  CUTRACE_SCENES_DEFAULT="${CUTRACE_SCENES_DIR}" CUTRACE_TEST_DATA="${CMAKE_CURRENT_SOURCE_DIR}/data")
target_compile_options(cutrace_test_support PRIVATE ${CUTRACE_WARNINGS})

# cutrace_test_suite(TARGET PREFIX SOURCES s... [PROPERTIES p v...]): a gtest executable whose tests
# CTest lists one by one (gtest_discover_tests, listed when ctest runs: no GPU needed to list the GPU
# suite), named PREFIX.Suite.Test, with the CTest properties given; a test that calls GTEST_SKIP()
# shows as skipped, not passed.
function(cutrace_test_suite target prefix)
  cmake_parse_arguments(S "" "" "SOURCES;PROPERTIES" ${ARGN})
  add_executable(${target} ${S_SOURCES})
  target_link_libraries(${target} PRIVATE cutrace_test_support GTest::gtest_main)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_options(${target} PRIVATE ${CUTRACE_WARNINGS})
  target_link_options(${target} PRIVATE ${CUTRACE_STATIC_RUNTIME})
  gtest_discover_tests(${target} TEST_PREFIX "${prefix}." DISCOVERY_MODE PRE_TEST DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES
                       PROPERTIES SKIP_REGULAR_EXPRESSION "\\[  SKIPPED \\]" ${S_PROPERTIES})
endfunction()

# Test sources are globbed (new test files join their suite); the library's sources are listed.
file(GLOB UNIT_SOURCES CONFIGURE_DEPENDS unit/*.cpp)
cutrace_test_suite(cutrace_tests unit SOURCES ${UNIT_SOURCES})
target_link_libraries(cutrace_tests PRIVATE nlohmann_json::nlohmann_json)
target_compile_definitions(cutrace_tests PRIVATE CUTRACE_CLI_PATH="$<TARGET_FILE:cutrace>")
add_dependencies(cutrace_tests cutrace)

# GPU tests: the public API with device = cuda; every test skips when no CUDA device is usable. One
# at a time (resource lock "gpu"; CPU tests still run beside them): some measure free device memory.
# Built only with the CUDA backend: without it there is nothing for them to test (some call the
# CUDA runtime directly for device arrays).
file(GLOB GPU_SOURCES CONFIGURE_DEPENDS gpu/*.cpp)
if(GPU_SOURCES AND CUTRACE_HAS_CUDA)
  cutrace_test_suite(cutrace_gpu_tests gpu SOURCES ${GPU_SOURCES} PROPERTIES RESOURCE_LOCK gpu)
endif()

# The verify suite (docs/verify.md): CI sizes by default; CUTRACE_VERIFY_SCALE=full and
# CUTRACE_VERIFY_DEVICES=cpu,cuda on the GPU machine (bench/verify_full.sh).
file(GLOB VERIFY_SOURCES CONFIGURE_DEPENDS verify/*.cpp)
cutrace_test_suite(cutrace_verify verify SOURCES ${VERIFY_SOURCES})

# The include layering (docs/architecture.md, "Layers"): the check first proves it finds each kind
# of offence in a made-up tree, then checks this one.
add_test(NAME layering.self_test COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/layering/check_layering.py --self-test)
add_test(NAME layering.includes COMMAND Python3::Interpreter ${CMAKE_CURRENT_SOURCE_DIR}/layering/check_layering.py ${PROJECT_SOURCE_DIR})

# The installed C++ package: installs this build into a temporary prefix, then configures, builds
# and runs the README's example (tests/install/consumer) against find_package(cutrace).
if(NOT SKBUILD)
  add_test(NAME install.find_package
           COMMAND ${CMAKE_COMMAND} -DBUILD_DIR=${PROJECT_BINARY_DIR} -DCONSUMER_DIR=${CMAKE_CURRENT_SOURCE_DIR}/install/consumer
                   -DREADME=${PROJECT_SOURCE_DIR}/README.md
                   -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/install-test -DGENERATOR=${CMAKE_GENERATOR}
                   -DCXX=${CMAKE_CXX_COMPILER} -P ${CMAKE_CURRENT_SOURCE_DIR}/install/test_install.cmake)
endif()

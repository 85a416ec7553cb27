cmake_minimum_required(VERSION 3.24)
project(cutrace VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# CUDA: on when nvcc is found (AUTO), or forced ON/OFF.
set(CUTRACE_CUDA AUTO CACHE STRING "Build the CUDA backend: AUTO, ON or OFF")
set(CUTRACE_HAS_CUDA 0)
if(NOT CUTRACE_CUDA STREQUAL "OFF")
  include(CheckLanguage)
  check_language(CUDA)
  if(CMAKE_CUDA_COMPILER)
    if(NOT DEFINED CMAKE_CUDA_ARCHITECTURES)
      set(CMAKE_CUDA_ARCHITECTURES 90)  # H100; override with -DCMAKE_CUDA_ARCHITECTURES=...
    endif()
    set(CMAKE_CUDA_RUNTIME_LIBRARY Static)
    set(CMAKE_CUDA_STANDARD 17)
    enable_language(CUDA)
    set(CUTRACE_HAS_CUDA 1)
  elseif(CUTRACE_CUDA STREQUAL "ON")
    message(FATAL_ERROR "CUTRACE_CUDA=ON but no CUDA compiler was found")
  endif()
endif()
message(STATUS "cutrace: CUDA backend ${CUTRACE_HAS_CUDA}")

find_package(Threads REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
set(ZLIB_USE_STATIC_LIBS ON)  # carried binaries: no shared zlib needed
find_package(ZLIB REQUIRED)

set(CUTRACE_WARNINGS -Wall -Wextra)
# No fma contraction on either side: the CPU and the GPU then round every operation the same way
# and return bit-identical hits (the oracle tests compare them exactly, ties aside).
add_compile_options($<$<COMPILE_LANGUAGE:CXX>:-ffp-contract=off>)

# ---- the library: one target per layer (src/CMakeLists.txt), cutrace_lib = all of them
include(GNUInstallDirs)
if(CUTRACE_HAS_CUDA)
  find_package(CUDAToolkit REQUIRED)
endif()
# CUTRACE_CUDA_FMAD=ON lets nvcc contract multiply-adds in the kernels (an experiment: GPU results
# then differ from the CPU's in the last bits, and the bit-exact oracle tests no longer hold)
option(CUTRACE_CUDA_FMAD "Contract multiply-adds in the CUDA kernels (experiment; breaks CPU = GPU bit equality)" OFF)
if(CUTRACE_CUDA_FMAD)
  set(CUTRACE_FMAD_FLAG --fmad=true)
else()
  set(CUTRACE_FMAD_FLAG --fmad=false)
endif()
add_subdirectory(src)
# binaries carried to other machines: no shared libstdc++/libgcc
set(CUTRACE_STATIC_RUNTIME -static-libstdc++ -static-libgcc)

# ---- the command-line tool
file(GLOB CUTRACE_CLI_SOURCES CONFIGURE_DEPENDS apps/cli/*.cpp)
add_executable(cutrace ${CUTRACE_CLI_SOURCES})
target_link_libraries(cutrace PRIVATE cutrace_lib CLI11::CLI11 nlohmann_json::nlohmann_json)
target_link_options(cutrace PRIVATE ${CUTRACE_STATIC_RUNTIME})
target_compile_options(cutrace PRIVATE ${CUTRACE_WARNINGS})
execute_process(COMMAND git rev-parse --short HEAD WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
                OUTPUT_VARIABLE CUTRACE_GIT_COMMIT OUTPUT_STRIP_TRAILING_WHITESPACE ERROR_QUIET)
if(CUTRACE_GIT_COMMIT)
  target_compile_definitions(cutrace PRIVATE CUTRACE_GIT_COMMIT="${CUTRACE_GIT_COMMIT}")
endif()

# ---- the Python package cutrace (nanobind); on by default when scikit-build-core drives the build
if(DEFINED SKBUILD)
  set(CUTRACE_PYTHON_DEFAULT ON)
else()
  set(CUTRACE_PYTHON_DEFAULT OFF)
endif()
option(CUTRACE_PYTHON "Build the Python module cutrace._cutrace (needs nanobind)" ${CUTRACE_PYTHON_DEFAULT})
if(CUTRACE_PYTHON)
  add_subdirectory(python)
endif()

# ---- loader fuzzing (tests/fuzz, docs/fuzzing.md): libFuzzer harnesses, clang only, in a build
# folder of their own (tests/fuzz/run_fuzz.sh configures one)
option(CUTRACE_FUZZ "Build the libFuzzer harnesses of the scene loaders (clang)" OFF)
if(CUTRACE_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "CUTRACE_FUZZ=ON needs clang (configure with CC=clang CXX=clang++)")
  endif()
  add_subdirectory(tests/fuzz)
endif()

# ---- the C++ package: `cmake --install BUILD --prefix DIR`, then find_package(cutrace) and link
# cutrace::cutrace (README, "Library"; tests/install builds a consumer against it). Not in wheels.
if(NOT SKBUILD)
  include(CMakePackageConfigHelpers)
  set(CUTRACE_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/cutrace)
  install(TARGETS ${CUTRACE_LIBRARY_TARGETS} EXPORT cutraceTargets
          ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(DIRECTORY include/cutrace DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(TARGETS cutrace RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(EXPORT cutraceTargets NAMESPACE cutrace:: DESTINATION ${CUTRACE_CMAKE_DIR})
  configure_package_config_file(cmake/cutraceConfig.cmake.in ${CMAKE_CURRENT_BINARY_DIR}/cutraceConfig.cmake
                                INSTALL_DESTINATION ${CUTRACE_CMAKE_DIR})
  write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/cutraceConfigVersion.cmake
                                   COMPATIBILITY SameMinorVersion)
  install(FILES ${CMAKE_CURRENT_BINARY_DIR}/cutraceConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/cutraceConfigVersion.cmake
          DESTINATION ${CUTRACE_CMAKE_DIR})
endif()

# ---- tests
option(CUTRACE_TESTS "Build the tests" ON)
if(CUTRACE_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

# ---- peers: other engines on cutrace's rays (bench/peers/; optional, needs libembree-dev)
option(CUTRACE_PEERS "Build the benchmark peers (bench/peers: Embree 3 from the system)" OFF)
if(CUTRACE_PEERS)
  add_subdirectory(bench/peers)
endif()

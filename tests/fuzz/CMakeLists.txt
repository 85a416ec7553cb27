# libFuzzer harnesses for the scene loaders (docs/fuzzing.md), built when CUTRACE_FUZZ=ON in a build
# folder of their own configured with clang:
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCUTRACE_FUZZ=ON -DCUTRACE_CUDA=OFF -DCUTRACE_PYTHON=OFF
#   cmake --build build-fuzz --target cutrace_fuzzers
# Only the scene layer's sources and the third-party implementations (src/third_party) are compiled
# with the fuzzer and sanitizer instrumentation, into a library of their own; the rest of the project
# is not needed by the harnesses.
set(CUTRACE_FUZZ_FLAGS -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1 -UNDEBUG)

# the scene layer's sources (src/CMakeLists.txt) and the third-party implementations (tinygltf), so
# the dependency's own reads are instrumented too, with the same configuration macros
get_target_property(CUTRACE_FUZZ_SCENE_SOURCES cutrace_scene SOURCES)
list(TRANSFORM CUTRACE_FUZZ_SCENE_SOURCES PREPEND ${PROJECT_SOURCE_DIR}/src/)
get_target_property(CUTRACE_THIRD_PARTY_DEFINITIONS cutrace_third_party INTERFACE_COMPILE_DEFINITIONS)
add_library(cutrace_fuzz_scene STATIC ${CUTRACE_FUZZ_SCENE_SOURCES} ${PROJECT_SOURCE_DIR}/src/core/file_io.cpp
            ${PROJECT_SOURCE_DIR}/src/third_party/implementations.cpp)
target_include_directories(cutrace_fuzz_scene PUBLIC ${PROJECT_SOURCE_DIR}/include PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_definitions(cutrace_fuzz_scene PUBLIC CUTRACE_HAS_CUDA=0 PRIVATE ${CUTRACE_THIRD_PARTY_DEFINITIONS})
target_compile_options(cutrace_fuzz_scene PUBLIC ${CUTRACE_FUZZ_FLAGS} PRIVATE ${CUTRACE_WARNINGS})
target_link_libraries(cutrace_fuzz_scene PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)

set(CUTRACE_FUZZERS)
foreach(loader obj ply gltf scene_json)
  add_executable(fuzz_${loader} fuzz_${loader}.cpp)
  target_link_libraries(fuzz_${loader} PRIVATE cutrace_fuzz_scene)
  target_link_options(fuzz_${loader} PRIVATE -fsanitize=fuzzer,address,undefined)
  list(APPEND CUTRACE_FUZZERS fuzz_${loader})
endforeach()
add_custom_target(cutrace_fuzzers DEPENDS ${CUTRACE_FUZZERS})

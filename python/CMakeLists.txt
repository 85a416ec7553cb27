# The Python package `cutrace`: the nanobind module cutrace._cutrace over cutrace_lib, staged with
# the package's .py files (and the CLI, for `python -m cutrace`) in ${CMAKE_BINARY_DIR}/python, so
# PYTHONPATH=<build>/python imports it straight from a build folder. Under scikit-build-core the
# same files are installed into the wheel.
find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir OUTPUT_VARIABLE CUTRACE_NB_DIR
                OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE CUTRACE_NB_RC ERROR_QUIET)
if(NOT CUTRACE_NB_RC EQUAL 0)
  message(FATAL_ERROR "CUTRACE_PYTHON=ON needs nanobind for ${Python_EXECUTABLE}: "
                      "${Python_EXECUTABLE} -m pip install nanobind")
endif()
# FORCE: a build folder reused by pip's isolated builds must not keep a deleted nanobind path
set(nanobind_DIR "${CUTRACE_NB_DIR}" CACHE PATH "nanobind's CMake package folder" FORCE)
find_package(nanobind CONFIG REQUIRED)

set(CUTRACE_PY_STAGE "${CMAKE_BINARY_DIR}/python/cutrace")

# GPU half of the queries (kernels + the CUDA query backend); without CUDA a stub that throws
if(CUTRACE_HAS_CUDA)
  add_library(cutrace_py_cuda STATIC src/gpu_queries.cu)
  target_compile_options(cutrace_py_cuda PRIVATE --expt-relaxed-constexpr --extended-lambda --fmad=false -lineinfo)
else()
  add_library(cutrace_py_cuda STATIC src/gpu_queries_stub.cpp)
  target_compile_options(cutrace_py_cuda PRIVATE ${CUTRACE_WARNINGS})
endif()
target_link_libraries(cutrace_py_cuda PRIVATE cutrace_lib)
set_target_properties(cutrace_py_cuda PROPERTIES POSITION_INDEPENDENT_CODE ON)

nanobind_add_module(_cutrace NB_STATIC NOMINSIZE
                    src/module.cpp src/arrays.cpp src/geometry_scene.cpp src/cpu_queries.cpp src/structures.cpp
                    src/instances.cpp)
# Debian's libz.a is not position-independent: the module takes zlib from the shared library, placed
# right after the library that uses it (cutrace_third_party, in CUTRACE_LINK_ORDER) and so before the
# static one the library brings along, which then adds nothing.
find_library(CUTRACE_ZLIB_SHARED NAMES libz.so libz.so.1 REQUIRED)
list(FIND CUTRACE_LINK_ORDER cutrace_third_party at)
math(EXPR at "${at} + 1")
set(CUTRACE_PY_LINK ${CUTRACE_LINK_ORDER})
list(INSERT CUTRACE_PY_LINK ${at} "${CUTRACE_ZLIB_SHARED}")
target_link_libraries(_cutrace PRIVATE cutrace_py_cuda ${CUTRACE_PY_LINK})
target_compile_options(_cutrace PRIVATE ${CUTRACE_WARNINGS})
target_compile_definitions(_cutrace PRIVATE CUTRACE_VERSION="${PROJECT_VERSION}")
# the static libstdc++/libgcc (and the CUDA runtime) stay private to the module: exported, they would
# interpose on other extensions' C++ runtime (importing open3d after cutrace failed with std::bad_cast)
target_link_options(_cutrace PRIVATE ${CUTRACE_STATIC_RUNTIME} -Wl,--exclude-libs,ALL)
set_target_properties(_cutrace PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CUTRACE_PY_STAGE}")

# the package's Python files and the CLI, copied beside the module
file(GLOB CUTRACE_PY_FILES CONFIGURE_DEPENDS cutrace/*.py cutrace/*.pyi cutrace/py.typed)
set(CUTRACE_PY_STAGED)
foreach(f ${CUTRACE_PY_FILES})
  get_filename_component(name "${f}" NAME)
  add_custom_command(OUTPUT "${CUTRACE_PY_STAGE}/${name}"
                     COMMAND ${CMAKE_COMMAND} -E copy_if_different "${f}" "${CUTRACE_PY_STAGE}/${name}"
                     DEPENDS "${f}" VERBATIM)
  list(APPEND CUTRACE_PY_STAGED "${CUTRACE_PY_STAGE}/${name}")
endforeach()
add_custom_command(OUTPUT "${CUTRACE_PY_STAGE}/bin/cutrace"
                   COMMAND ${CMAKE_COMMAND} -E make_directory "${CUTRACE_PY_STAGE}/bin"
                   COMMAND ${CMAKE_COMMAND} -E copy_if_different $<TARGET_FILE:cutrace> "${CUTRACE_PY_STAGE}/bin/cutrace"
                   DEPENDS cutrace VERBATIM)
add_custom_target(cutrace_py_package ALL DEPENDS ${CUTRACE_PY_STAGED} "${CUTRACE_PY_STAGE}/bin/cutrace")
add_dependencies(_cutrace cutrace_py_package)

if(SKBUILD)
  # the wheel: python/cutrace/*.py come from wheel.packages (pyproject.toml); module and CLI from here
  install(TARGETS _cutrace LIBRARY DESTINATION cutrace)
  install(TARGETS cutrace RUNTIME DESTINATION cutrace/bin)
endif()

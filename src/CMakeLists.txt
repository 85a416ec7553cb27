# The library, one target per layer (docs/architecture.md, "Layers"; tests/layering checks the
# includes): each links only the layers below it. Sources are listed here, file by file; a source
# under src/ that no list names stops the configure (the check at the end of this file).
#   core < geometry < accel < scene < builders < trace < render;  cutrace_lib = all of them.

# Third-party implementations (tinygltf, stb_image/stb_image_write, tinyexr), compiled once, in one
# translation unit without the project's warnings. Their configuration macros are public to the
# layers using them, so every translation unit sees the same declarations.
add_library(cutrace_third_party STATIC third_party/implementations.cpp)
target_compile_definitions(cutrace_third_party PUBLIC
  TINYGLTF_NO_STB_IMAGE TINYGLTF_NO_STB_IMAGE_WRITE TINYGLTF_NO_EXTERNAL_IMAGE
  STBI_WRITE_NO_STDIO STBI_NO_STDIO STBI_ONLY_PNG STBI_ONLY_JPEG STBI_ONLY_HDR)
target_link_libraries(cutrace_third_party PRIVATE nlohmann_json::nlohmann_json ZLIB::ZLIB)
set_target_properties(cutrace_third_party PROPERTIES POSITION_INDEPENDENT_CODE ON)

set(CUTRACE_LAYER_TARGETS)
# cutrace_layer(NAME [SOURCES s...] [CUDA_SOURCES s...] [NO_CUDA_SOURCES s...] [DEPS t...] [PRIVATE_DEPS t...])
# A static library (or an interface library without sources) cutrace_NAME, exported as cutrace::NAME.
function(cutrace_layer name)
  cmake_parse_arguments(L "" "" "SOURCES;CUDA_SOURCES;NO_CUDA_SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  set(target cutrace_${name})
  set(sources ${L_SOURCES})
  if(CUTRACE_HAS_CUDA)
    list(APPEND sources ${L_CUDA_SOURCES})
  else()
    list(APPEND sources ${L_NO_CUDA_SOURCES})
  endif()
  if(sources)
    add_library(${target} STATIC ${sources})
    target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/src)
    target_link_libraries(${target} PUBLIC ${L_DEPS} PRIVATE ${L_PRIVATE_DEPS})
    target_compile_options(${target} PRIVATE $<$<COMPILE_LANGUAGE:CXX>:${CUTRACE_WARNINGS}>
      $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr --extended-lambda -lineinfo -Xptxas=-warn-spills ${CUTRACE_FMAD_FLAG}>)
    set_target_properties(${target} PROPERTIES POSITION_INDEPENDENT_CODE ON CUDA_SEPARABLE_COMPILATION OFF)
  else()
    add_library(${target} INTERFACE)
    target_link_libraries(${target} INTERFACE ${L_DEPS})
  endif()
  set_target_properties(${target} PROPERTIES EXPORT_NAME ${name})
  add_library(cutrace::${name} ALIAS ${target})
  set(CUTRACE_LAYER_TARGETS ${CUTRACE_LAYER_TARGETS} ${target} PARENT_SCOPE)
  set(CUTRACE_LISTED_SOURCES ${CUTRACE_LISTED_SOURCES} ${L_SOURCES} ${L_CUDA_SOURCES} ${L_NO_CUDA_SOURCES} PARENT_SCOPE)
endfunction()
set(CUTRACE_LISTED_SOURCES third_party/implementations.cpp)

cutrace_layer(core
  SOURCES core/file_io.cpp core/parallel.cpp
  CUDA_SOURCES core/cuda/cuda_util.cu)
target_include_directories(cutrace_core PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>
                                               $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_definitions(cutrace_core PUBLIC CUTRACE_HAS_CUDA=${CUTRACE_HAS_CUDA})
target_link_libraries(cutrace_core PUBLIC Threads::Threads)
if(CUTRACE_HAS_CUDA)
  target_link_libraries(cutrace_core PUBLIC CUDA::cudart_static)
endif()

cutrace_layer(geometry DEPS cutrace_core)  # header-only
cutrace_layer(accel DEPS cutrace_geometry)  # header-only

cutrace_layer(scene
  SOURCES scene/demo_scene.cpp scene/gltf_loader.cpp scene/loader_util.cpp scene/obj_loader.cpp
          scene/ply_loader.cpp scene/procedural.cpp scene/scene.cpp scene/scene_json.cpp
          scene/texture_store.cpp
  DEPS cutrace_accel
  PRIVATE_DEPS cutrace_third_party nlohmann_json::nlohmann_json)

cutrace_layer(builders
  SOURCES builders/accel_builder.cpp builders/bvh_builder.cpp builders/cwbvh_builder.cpp
          builders/hierarchical_grid_builder.cpp builders/kdtree_builder.cpp builders/lbvh_builder.cpp
          builders/uniform_grid_builder.cpp builders/bvh_wide_cpu_builder.cpp builders/structure_file.cpp
          builders/instance_builder.cpp
          builders/accel_refit.cpp
  CUDA_SOURCES builders/cuda/gpu_bvh_builder.cu builders/cuda/gpu_refit.cu
  DEPS cutrace_accel)

cutrace_layer(trace
  SOURCES trace/tracer.cpp trace/ray_io.cpp trace/point_queries.cpp trace/cpu/cpu_backend.cpp
          trace/cpu/cpu_points.cpp trace/cpu/cpu_walk.cpp trace/cpu/wide_kernels.cpp trace/cpu/cpu_instances.cpp
  CUDA_SOURCES trace/cuda/brute_force_launch.cu trace/cuda/cuda_backend.cu trace/cuda/device_info.cu
               trace/cuda/trace_bvh.cu trace/cuda/trace_cwbvh.cu trace/cuda/trace_grid.cu
               trace/cuda/trace_kdtree.cu trace/cuda/wavefront.cu trace/cuda/cuda_points.cu trace/cuda/cuda_walk.cu
               trace/cuda/cuda_instances.cu
  NO_CUDA_SOURCES trace/no_cuda.cpp
  DEPS cutrace_builders cutrace_scene)

cutrace_layer(render
  SOURCES render/image_io.cpp render/renderer.cpp
  CUDA_SOURCES render/render_cuda.cu
  NO_CUDA_SOURCES render/no_cuda.cpp
  DEPS cutrace_trace
  PRIVATE_DEPS cutrace_third_party)

# The whole library: what the front ends link, exported as cutrace::cutrace.
add_library(cutrace_lib INTERFACE)
target_link_libraries(cutrace_lib INTERFACE cutrace_render)
set_target_properties(cutrace_lib PROPERTIES EXPORT_NAME cutrace)
add_library(cutrace::cutrace ALIAS cutrace_lib)
set(CUTRACE_LIBRARY_TARGETS cutrace_third_party ${CUTRACE_LAYER_TARGETS} cutrace_lib PARENT_SCOPE)
# The static libraries in link order (each before those it uses), for a link line that must place
# something right after the third-party implementations (the Python module's shared zlib).
set(CUTRACE_LINK_ORDER cutrace_render cutrace_trace cutrace_builders cutrace_scene cutrace_third_party cutrace_core PARENT_SCOPE)

# Every library source under src/ is in exactly one list above (the front ends' sources live in
# apps/, python/ and bench/; this glob only checks, it builds nothing).
file(GLOB_RECURSE CUTRACE_SOURCES_ON_DISK CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}
     ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/*.cu)
foreach(f ${CUTRACE_SOURCES_ON_DISK})
  list(FIND CUTRACE_LISTED_SOURCES ${f} at)
  if(at EQUAL -1)
    message(FATAL_ERROR "src/${f} is in no target: add it to the list of its layer in src/CMakeLists.txt")
  endif()
endforeach()

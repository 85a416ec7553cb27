# Peers: other engines measured on cutrace's rays (docs/benchmarks.md). Optional: configure with
# -DCUTRACE_PEERS=ON; needs Debian's libembree-dev (Embree 3, scripts/install.sh with
# CUTRACE_PEERS=1). The peers link the system's libraries, never code copied into this repository.
find_package(embree 3 REQUIRED)
message(STATUS "cutrace: Embree peer against Embree ${embree_VERSION}")

add_executable(embree_peer embree_peer.cpp)
target_link_libraries(embree_peer PRIVATE cutrace_lib embree CLI11::CLI11 nlohmann_json::nlohmann_json)
target_include_directories(embree_peer PRIVATE ${PROJECT_SOURCE_DIR}/apps/cli)
target_compile_options(embree_peer PRIVATE ${CUTRACE_WARNINGS})
if(CUTRACE_GIT_COMMIT)
  target_compile_definitions(embree_peer PRIVATE CUTRACE_GIT_COMMIT="${CUTRACE_GIT_COMMIT}")
endif()
# Carried with its libraries (bench/peers/stage.sh): look in <binary dir>/lib first, for the
# binary's own dependencies and theirs (DT_RPATH, not RUNPATH, so libembree3 finds libtbb there too).
set_target_properties(embree_peer PROPERTIES BUILD_RPATH "\$ORIGIN/lib" BUILD_WITH_INSTALL_RPATH OFF)
target_link_options(embree_peer PRIVATE "LINKER:--disable-new-dtags")

if(CUTRACE_TESTS)
  add_test(NAME peers COMMAND ${PROJECT_SOURCE_DIR}/bench/peers/smoke_test.sh $<TARGET_FILE:cutrace>
                                $<TARGET_FILE:embree_peer> ${CUTRACE_SCENES_DIR})
endif()

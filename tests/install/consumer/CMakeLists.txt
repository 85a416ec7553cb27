# The README's example of using the installed C++ package: tests/install/test_install.cmake copies
# the README's code block to main.cpp beside this file's copy, then configures and builds it.
cmake_minimum_required(VERSION 3.24)
project(cutrace_consumer LANGUAGES CXX)
find_package(cutrace 0.1 REQUIRED)
add_executable(hello_cutrace main.cpp)
target_link_libraries(hello_cutrace PRIVATE cutrace::cutrace)

cmake_minimum_required(VERSION 3.18)
project(sphflume LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(SPHFLUME_BUILD_PYTHON "Build the pybind11 extension sphflume._core" OFF)
option(SPHFLUME_BUILD_TESTS "Build the C++ unit tests (doctest, CTest)" ON)
option(SPHFLUME_BUILD_BENCHMARKS "Build the C++ benchmark executables" ON)
option(SPHFLUME_WERROR "Treat compiler warnings as errors" OFF)
# -march=native lets the pair loops run four pairs at a time (AVX2) on the machine that builds
# them; the README's install builds for that machine. Turn it off for a portable build
# (-DSPHFLUME_NATIVE=OFF, or SKBUILD_CMAKE_DEFINE=SPHFLUME_NATIVE=OFF with pip).
option(SPHFLUME_NATIVE "Compile for this machine's CPU (-march=native)" ON)
option(SPHFLUME_OPENMP "Use OpenMP when the compiler has it" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)

add_library(sphflume_physics STATIC
  cpp/src/particles.cpp
  cpp/src/cell_grid.cpp
  cpp/src/config.cpp
  cpp/src/dispatch.cpp
  cpp/src/simulation.cpp
  cpp/src/thread_governor.cpp
  cpp/src/wall_function.cpp
)
target_include_directories(sphflume_physics PUBLIC cpp/include)
target_link_libraries(sphflume_physics PUBLIC Eigen3::Eigen)
# Strict warnings; no -ffast-math anywhere (it would break the NaN diagnostics).
# -fno-math-errno only stops sqrt from setting errno, which nothing reads: without it every
# square root in a pair loop carries a branch to the library call, and the loops cannot
# vectorise. NaN and infinity behave as before.
target_compile_options(sphflume_physics PUBLIC -Wall -Wextra -Wpedantic -fno-math-errno)
if(SPHFLUME_WERROR)
  target_compile_options(sphflume_physics PUBLIC -Werror)
endif()
if(SPHFLUME_NATIVE)
  target_compile_options(sphflume_physics PUBLIC -march=native)
endif()
if(SPHFLUME_OPENMP)
  find_package(OpenMP COMPONENTS CXX)
  if(OpenMP_CXX_FOUND)
    target_link_libraries(sphflume_physics PUBLIC OpenMP::OpenMP_CXX)
    target_compile_definitions(sphflume_physics PUBLIC SPHFLUME_HAVE_OPENMP=1)
  endif()
endif()

if(SPHFLUME_BUILD_PYTHON)
  find_package(Python COMPONENTS Interpreter Development.Module REQUIRED)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core MODULE
    cpp/bindings/module.cpp
    cpp/bindings/register_config.cpp
    cpp/bindings/register_simulation.cpp
  )
  target_link_libraries(_core PRIVATE sphflume_physics)
  target_compile_definitions(_core PRIVATE SPHFLUME_VERSION="${SKBUILD_PROJECT_VERSION}")
  install(TARGETS _core DESTINATION sphflume)
endif()

if(SPHFLUME_BUILD_TESTS)
  enable_testing()
  find_path(DOCTEST_INCLUDE_DIR doctest/doctest.h REQUIRED)
  add_executable(sphflume_cpp_tests
    tests/cpp/main.cpp
    tests/cpp/test_kernels.cpp
    tests/cpp/test_neighbours.cpp
    tests/cpp/test_eos.cpp
    tests/cpp/test_integrators.cpp
    tests/cpp/test_reference.cpp
    tests/cpp/test_determinism.cpp
    tests/cpp/test_wall_function.cpp
    tests/cpp/test_thread_governor.cpp
    tests/cpp/test_list_reuse.cpp
    tests/cpp/test_huge_pages.cpp
  )
  target_include_directories(sphflume_cpp_tests PRIVATE ${DOCTEST_INCLUDE_DIR} tests/cpp)
  target_link_libraries(sphflume_cpp_tests PRIVATE sphflume_physics)
  add_test(NAME sphflume_cpp_tests COMMAND sphflume_cpp_tests)
endif()

if(SPHFLUME_BUILD_BENCHMARKS)
  add_executable(bench_step benchmarks/bench_step.cpp)
  target_link_libraries(bench_step PRIVATE sphflume_physics)
  # Whether the two cores share a cache at the moment (benchmarks/core_to_core.cpp).
  find_package(Threads REQUIRED)
  add_executable(core_to_core benchmarks/core_to_core.cpp)
  target_link_libraries(core_to_core PRIVATE Threads::Threads)
endif()

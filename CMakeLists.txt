cmake_minimum_required(VERSION 3.20)
project(grains VERSION 0.2.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(GRAINS_HEAVY_CHECKS "Heavy validation mode (GRAINS_ASSERT on, every neighbour list checked against an all-pairs search)" OFF)
option(GRAINS_NATIVE "Tune for the build machine (-march=native)" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenMP REQUIRED)
find_package(fmt REQUIRED)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(PkgConfig REQUIRED)
pkg_check_modules(TOMLPP REQUIRED IMPORTED_TARGET tomlplusplus)
find_package(CLI11 CONFIG REQUIRED)
find_package(GTest REQUIRED)
find_package(benchmark REQUIRED)
# SuiteSparse (Debian libsuitesparse-dev 5.x ships no CMake package): UMFPACK,
# KLU and CHOLMOD for the static method's sparse solves.
find_path(SUITESPARSE_INCLUDE_DIR umfpack.h PATH_SUFFIXES suitesparse REQUIRED)
foreach(lib umfpack klu cholmod amd colamd btf suitesparseconfig)
  find_library(SUITESPARSE_${lib}_LIBRARY ${lib} REQUIRED)
  list(APPEND SUITESPARSE_LIBRARIES ${SUITESPARSE_${lib}_LIBRARY})
endforeach()

set(GRAINS_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wno-unknown-pragmas)
set(GRAINS_OPT)
if(GRAINS_NATIVE)
  list(APPEND GRAINS_OPT -march=native)
else()
  message(STATUS "grains: GRAINS_NATIVE=OFF: for the baseline x86-64 the force loop stays scalar "
                 "(no gathers before AVX2): about a quarter slower on one thread (docs/performance.md, \"The pair loop on AVX2\")")
endif()
# No -ffast-math: results must be bitwise reproducible and IEEE-exact in the tests.
list(APPEND GRAINS_OPT -fno-math-errno)

# Physics library: Eigen and SuiteSparse (and OpenMP for the force loop).
add_library(grains_core
  src/grains/params.cpp
  src/grains/neighbor.cpp
  src/grains/system.cpp
  src/grains/analysis.cpp
  src/grains/sample.cpp
  src/grains/protocols/preparation.cpp
  src/grains/protocols/biaxial.cpp
  src/grains/static/stiffness.cpp
  src/grains/static/increment.cpp
  src/grains/static/solver.cpp
)
target_include_directories(grains_core PUBLIC src)
target_include_directories(grains_core SYSTEM PRIVATE ${SUITESPARSE_INCLUDE_DIR})
target_link_libraries(grains_core PUBLIC Eigen3::Eigen OpenMP::OpenMP_CXX PRIVATE ${SUITESPARSE_LIBRARIES})
target_compile_options(grains_core PRIVATE ${GRAINS_WARNINGS} ${GRAINS_OPT})
# The time step: no floating-point traps (none is enabled, nothing reads the
# flags), so that the compiler may compute the division of the contact
# boundary's share on both sides of its select: the pair loop's branch-free
# kernel then vectorizes with AVX2 as well, not only where AVX-512's masks
# stand in (docs/performance.md, "The pair loop on AVX2"). Every value stays
# the same (the same tables byte for byte). Not for the other files: there
# the compiler then arranges some of the static method's arithmetic
# otherwise, and its last digits move.
# (tests/CMakeLists.txt compiles it again with the same, for the check.)
set(GRAINS_STEP_OPT -fno-trapping-math)
set_source_files_properties(src/grains/system.cpp PROPERTIES COMPILE_OPTIONS "${GRAINS_STEP_OPT}")
target_compile_definitions(grains_core PUBLIC GRAINS_VERSION="${PROJECT_VERSION}")
if(GRAINS_HEAVY_CHECKS)
  target_compile_definitions(grains_core PUBLIC GRAINS_HEAVY_CHECKS=1)
endif()

# I/O layer: TOML, HDF5, CSV, JSON, text samples.
add_library(grains_io
  src/io/config.cpp
  src/io/hdf5_sample.cpp
  src/io/text_sample.cpp
  src/io/output.cpp
  src/io/records.cpp
  src/io/checkpoint.cpp
  src/io/vtk.cpp
  src/io/study_params.cpp
  src/io/sweep.cpp
)
target_include_directories(grains_io PUBLIC src ${HDF5_INCLUDE_DIRS})
target_link_libraries(grains_io PUBLIC grains_core fmt::fmt PkgConfig::TOMLPP ${HDF5_C_LIBRARIES})
target_compile_options(grains_io PRIVATE ${GRAINS_WARNINGS} ${GRAINS_OPT})

add_executable(grains apps/grains.cpp apps/commands.cpp apps/common.cpp apps/run.cpp apps/ensemble.cpp apps/aggregate.cpp apps/render.cpp
  apps/snapshot.cpp apps/run_tables.cpp)
target_link_libraries(grains PRIVATE grains_io CLI11::CLI11)
target_compile_options(grains PRIVATE ${GRAINS_WARNINGS} ${GRAINS_OPT})
target_compile_definitions(grains PRIVATE GRAINS_PYTHON_DIR="${PROJECT_SOURCE_DIR}/python")

add_executable(bench_step bench/bench_step.cpp)
target_link_libraries(bench_step PRIVATE grains_io benchmark::benchmark)
target_compile_definitions(bench_step PRIVATE GRAINS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(bench_step PRIVATE ${GRAINS_OPT})

add_executable(bench_static bench/bench_static.cpp)
target_link_libraries(bench_static PRIVATE grains_io benchmark::benchmark)
target_compile_options(bench_static PRIVATE ${GRAINS_OPT})

enable_testing()
add_subdirectory(tests)

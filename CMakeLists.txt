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

# The commands (run, resume, ensemble, aggregate, render) as a library: the
# command line (apps/grains.cpp: CLI11) and the Python module call the same.
add_library(grains_app apps/commands.cpp apps/common.cpp apps/run.cpp apps/ensemble.cpp apps/aggregate.cpp
  apps/render.cpp apps/snapshot.cpp apps/run_tables.cpp)
target_include_directories(grains_app PUBLIC apps)
target_link_libraries(grains_app PUBLIC grains_io)
target_compile_options(grains_app PRIVATE ${GRAINS_WARNINGS} ${GRAINS_OPT})
target_compile_definitions(grains_app PRIVATE GRAINS_PYTHON_DIR="${PROJECT_SOURCE_DIR}/python")

add_executable(grains apps/grains.cpp)
target_link_libraries(grains PRIVATE grains_app CLI11::CLI11)
target_compile_options(grains PRIVATE ${GRAINS_WARNINGS} ${GRAINS_OPT})

# The libraries go into the Python module too (a shared object): position
# independent code, without interposition of their own functions (the calls
# inside them bind and inline as in the executable's code; docs/performance.md).
set_target_properties(grains_core grains_io grains_app PROPERTIES POSITION_INDEPENDENT_CODE ON)
foreach(t grains_core grains_io grains_app)
  target_compile_options(${t} PRIVATE -fno-semantic-interposition)
endforeach()

# The Python module `grains` (pybind11; docs/python.md): build/python/grains,
# importable with PYTHONPATH=build/python, installed for /usr/bin/python3.
# Debian's /usr/bin/python3 (numpy, scipy, matplotlib, h5py come from its
# packages), not another python3 first on PATH.
set(GRAINS_PYTHON "/usr/bin/python3" CACHE FILEPATH "the Python interpreter the module is built for")
set(Python3_EXECUTABLE ${GRAINS_PYTHON})
find_package(Python3 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
find_package(pybind11 CONFIG REQUIRED)
set(GRAINS_PY_DIR ${CMAKE_BINARY_DIR}/python/grains)
pybind11_add_module(grains_python python/module/module.cpp)
set_target_properties(grains_python PROPERTIES OUTPUT_NAME _core LIBRARY_OUTPUT_DIRECTORY ${GRAINS_PY_DIR})
target_link_libraries(grains_python PRIVATE grains_app)
target_compile_options(grains_python PRIVATE ${GRAINS_WARNINGS} ${GRAINS_OPT})
# The package's Python files, and render.py (the pictures' drawing) as grains._render.
set(GRAINS_PY_FILES python/grains/__init__.py python/grains/_toml.py python/grains/outputs.py)
set(GRAINS_PY_COPIES)
foreach(f ${GRAINS_PY_FILES} python/render.py)
  get_filename_component(name ${f} NAME)
  if(name STREQUAL "render.py")
    set(name _render.py)
  endif()
  add_custom_command(OUTPUT ${GRAINS_PY_DIR}/${name}
                     COMMAND ${CMAKE_COMMAND} -E copy ${PROJECT_SOURCE_DIR}/${f} ${GRAINS_PY_DIR}/${name}
                     DEPENDS ${PROJECT_SOURCE_DIR}/${f})
  list(APPEND GRAINS_PY_COPIES ${GRAINS_PY_DIR}/${name})
endforeach()
add_custom_target(grains_python_files ALL DEPENDS ${GRAINS_PY_COPIES})
add_dependencies(grains_python grains_python_files)
set(GRAINS_PYTHON_INSTALL_DIR "lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages" CACHE STRING
    "where cmake --install puts the Python package, under the prefix (Debian's /usr/bin/python3 reads /usr/local/lib/python3.X/dist-packages)")
install(TARGETS grains RUNTIME DESTINATION bin)
install(TARGETS grains_python LIBRARY DESTINATION ${GRAINS_PYTHON_INSTALL_DIR}/grains)
install(FILES ${GRAINS_PY_COPIES} DESTINATION ${GRAINS_PYTHON_INSTALL_DIR}/grains)

add_executable(bench_step bench/bench_step.cpp)
target_link_libraries(bench_step PRIVATE grains_io benchmark::benchmark)
target_compile_definitions(bench_step PRIVATE GRAINS_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_compile_options(bench_step PRIVATE ${GRAINS_OPT})

add_executable(bench_static bench/bench_static.cpp)
target_link_libraries(bench_static PRIVATE grains_io benchmark::benchmark)
target_compile_options(bench_static PRIVATE ${GRAINS_OPT})

enable_testing()
add_subdirectory(tests)

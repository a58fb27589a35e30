# Three tiers (STYLE.md): unit/, physics/ (closed-form checks), regression/.
# Every test binary is a GoogleTest executable registered with ctest.
include(GoogleTest)

function(grains_test name)
  add_executable(${name} ${ARGN})
  target_link_libraries(${name} PRIVATE grains_io GTest::gtest GTest::gtest_main)
  # tests/: the shared helpers are "common/test_helpers.hpp".
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(${name} PRIVATE
    GRAINS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    GRAINS_BINARY="$<TARGET_FILE:grains>")
  add_dependencies(${name} grains)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

grains_test(unit_tests
  unit/test_config.cpp
  unit/test_io.cpp
  unit/test_neighbor.cpp
  unit/test_analysis.cpp
  unit/test_sample.cpp
  unit/test_vtk.cpp
  unit/test_spin_barrier.cpp
  unit/test_sweep.cpp
  unit/test_study_params.cpp
  unit/test_grain_storage.cpp
  unit/test_gather.cpp
)

# core/gather.hpp for each x86 instruction set (test_gather.cpp runs those
# the machine has); the test file itself as the engine is built (GRAINS_OPT).
# Elsewhere only the engine's own build of it is tested.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(GRAINS_GATHER_ISA_FLAGS_scalar -march=x86-64 -mtune=generic)
  set(GRAINS_GATHER_ISA_FLAGS_avx2 -march=haswell)
  set(GRAINS_GATHER_ISA_FLAGS_avx512 -march=skylake-avx512)
  foreach(isa scalar avx2 avx512)
    add_library(gather_${isa} OBJECT unit/gather_isa.cpp)
    target_include_directories(gather_${isa} PRIVATE ${PROJECT_SOURCE_DIR}/src)
    target_compile_definitions(gather_${isa} PRIVATE GRAINS_GATHER_NAME=gather_${isa})
    target_compile_options(gather_${isa} PRIVATE ${GRAINS_GATHER_ISA_FLAGS_${isa}})
    target_sources(unit_tests PRIVATE $<TARGET_OBJECTS:gather_${isa}>)
  endforeach()
  target_compile_definitions(unit_tests PRIVATE GRAINS_GATHER_X86_PATHS)
endif()
set_source_files_properties(unit/test_gather.cpp PROPERTIES COMPILE_OPTIONS "${GRAINS_OPT}")

grains_test(physics_tests
  physics/test_collision.cpp
  physics/test_kernel.cpp
  physics/test_energy.cpp
  physics/test_coulomb.cpp
  physics/test_objectivity.cpp
  physics/test_momentum.cpp
  physics/test_periodic.cpp
  physics/test_shear.cpp
  physics/test_stress.cpp
  physics/test_domains.cpp
  physics/test_walls.cpp
  physics/test_stiffness.cpp
  physics/test_contact_pieces.cpp
)

grains_test(regression_tests
  regression/test_preparation.cpp
  regression/test_determinism.cpp
  regression/test_cli.cpp
  regression/test_restart.cpp
  regression/test_stages.cpp
  regression/test_run.cpp
  regression/test_ensemble.cpp
  regression/test_render.cpp
  regression/test_fuzz.cpp
  regression/test_checkpoint_compat.cpp
  regression/test_snapshot.cpp
)
# The snapshot writers of `grains run`, tested as they are (test_snapshot.cpp).
target_link_libraries(regression_tests PRIVATE grains_app)

# `grains ensemble` under mpirun (two ranks on this machine), where OpenMPI's
# launcher is installed (scripts/deps.sh installs it): label mpi, in the
# default run.
find_program(GRAINS_MPIRUN NAMES mpirun)
if(GRAINS_MPIRUN)
  add_executable(mpi_tests regression/test_ensemble_mpi.cpp)
  target_link_libraries(mpi_tests PRIVATE grains_io GTest::gtest GTest::gtest_main)
  target_include_directories(mpi_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
  target_compile_definitions(mpi_tests PRIVATE
    GRAINS_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    GRAINS_BINARY="$<TARGET_FILE:grains>" GRAINS_MPIRUN="${GRAINS_MPIRUN}")
  add_dependencies(mpi_tests grains)
  gtest_discover_tests(mpi_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 LABELS mpi)
endif()

# The plotting and rendering scripts, with Debian's Python (numpy, matplotlib).
find_program(GRAINS_SYSTEM_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(GRAINS_SYSTEM_PYTHON)
  add_test(NAME python.plot_stage
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_plot_stage.py)
  set_tests_properties(python.plot_stage PROPERTIES TIMEOUT 300)
  add_test(NAME python.plot_aggregate
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_plot_aggregate.py)
  set_tests_properties(python.plot_aggregate PROPERTIES TIMEOUT 300)
  add_test(NAME python.render
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_render.py)
  set_tests_properties(python.render PROPERTIES TIMEOUT 300)
  # The snapshots' ParaView files read by VTK's own reader (skipped, exit 77,
  # where python3-vtk9 is not installed: not a build dependency).
  add_test(NAME python.vtp_vtk
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_vtp_vtk.py)
  set_tests_properties(python.vtp_vtk PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77
                       ENVIRONMENT "GRAINS_BIN=$<TARGET_FILE:grains>")
  add_test(NAME python.shear_scripts
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/test_shear_scripts.py)
  set_tests_properties(python.shear_scripts PROPERTIES TIMEOUT 300)
  # The module grains (docs/python.md): its pytest suite, the example script
  # and the notebook, from the build tree.
  set(GRAINS_PY_ENV "PYTHONPATH=${CMAKE_BINARY_DIR}/python" "GRAINS_BIN=$<TARGET_FILE:grains>"
      "PYDEVD_DISABLE_FILE_VALIDATION=1")
  add_test(NAME python.api
           COMMAND ${GRAINS_SYSTEM_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/python/api)
  add_test(NAME python.quickstart
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${PROJECT_SOURCE_DIR}/examples/python/quickstart.py
                   ${CMAKE_CURRENT_BINARY_DIR}/quickstart)
  add_test(NAME python.notebook
           COMMAND ${GRAINS_SYSTEM_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/python/api/run_notebook.py
                   ${PROJECT_SOURCE_DIR}/examples/python/quickstart.ipynb
           WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  set_tests_properties(python.api python.quickstart python.notebook PROPERTIES TIMEOUT 600 ENVIRONMENT "${GRAINS_PY_ENV}")
  set_property(TEST python.api python.quickstart APPEND PROPERTY ENVIRONMENT "MPLBACKEND=Agg")
  set_tests_properties(python.api PROPERTIES COST 100)
  # cmake --install puts a module that imports on its own (no build tree on the path).
  set(GRAINS_PY_PREFIX ${CMAKE_CURRENT_BINARY_DIR}/install_prefix)
  add_test(NAME python.install
           COMMAND sh -c "rm -rf '${GRAINS_PY_PREFIX}' && '${CMAKE_COMMAND}' --install '${CMAKE_BINARY_DIR}' --prefix '${GRAINS_PY_PREFIX}' > /dev/null && cd / && PYTHONPATH='${GRAINS_PY_PREFIX}/${GRAINS_PYTHON_INSTALL_DIR}' '${GRAINS_SYSTEM_PYTHON}' -c \"import grains; assert grains.__file__.startswith('${GRAINS_PY_PREFIX}'), grains.__file__; s = grains.Study(); print(grains.__file__, s, grains.Sample.gas(10))\"")
endif()

# The pair loop vectorizes (GCC's report; tests/build/pair_loop_vectorized.sh),
# compiled with the build's own options for system.cpp; skipped for a target
# without AVX2 (the baseline x86-64 of -DGRAINS_NATIVE=OFF: no gathers, and
# GCC 12 leaves the loop scalar).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set(GRAINS_SYSTEM_CPP_FLAGS -O3 -DNDEBUG ${GRAINS_OPT} ${GRAINS_STEP_OPT} -fPIC -fno-semantic-interposition
      ${OpenMP_CXX_FLAGS} -std=c++20
      "-I$<JOIN:$<TARGET_PROPERTY:Eigen3::Eigen,INTERFACE_INCLUDE_DIRECTORIES>,;-I>")
  add_test(NAME build.pair_loop_vectorized
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/build/pair_loop_vectorized.sh ${PROJECT_SOURCE_DIR}
                   ${CMAKE_CXX_COMPILER} ${GRAINS_SYSTEM_CPP_FLAGS}
           COMMAND_EXPAND_LISTS)
  set_tests_properties(build.pair_loop_vectorized PROPERTIES TIMEOUT 300 SKIP_RETURN_CODE 77 COST 200)
endif()

# The repository on its own: a clone into an empty folder builds and runs a
# short study (tests/standalone/clone_build.sh; skipped outside a git checkout).
find_program(GRAINS_GIT NAMES git)
if(GRAINS_GIT)
  add_test(NAME standalone.clone_build
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/standalone/clone_build.sh ${PROJECT_SOURCE_DIR})
  # COST: started first, beside the others (a fresh build has no timings yet,
  # and at the end of the list it ran alone: 105 of a suite's 587 s).
  set_tests_properties(standalone.clone_build PROPERTIES TIMEOUT 900 SKIP_RETURN_CODE 77 COST 1000)
endif()

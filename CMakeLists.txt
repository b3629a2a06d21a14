cmake_minimum_required(VERSION 3.20)
project(cubecorr VERSION 0.1.0 LANGUAGES CXX)

# One project, several products: the flight core library, the ground-only truth model,
# the pybind11 module flight._core, C++ unit tests, and (later) the FSW executable and PIL image.

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(CUBECORR_BUILD_TESTS "Build the C++ unit tests (ctest)" OFF)
option(CUBECORR_BUILD_PYTHON "Build the pybind11 module flight._core" ON)

# Eigen comes from Debian's libeigen3-dev, which the Makefile installs (see docs/build.md).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)

# The flight core: no exceptions on the flight path, no RTTI needed. Bit-exact results across
# builds need IEEE semantics, so no -ffast-math anywhere and FMA contraction is off.
set(CUBECORR_FLIGHT_FLAGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
    -ffp-contract=off)

file(GLOB CUBECORR_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/src/*.cpp)
add_library(cubecorr_core STATIC ${CUBECORR_CORE_SOURCES})
target_include_directories(cubecorr_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/include)
target_link_libraries(cubecorr_core PUBLIC Eigen3::Eigen)
target_compile_options(cubecorr_core PRIVATE ${CUBECORR_FLIGHT_FLAGS} -fno-exceptions)
# Fixed-size Eigen types only in the flight core. EIGEN_NO_MALLOC turns any heap allocation by
# Eigen inside these sources into an eigen_assert failure in assert-enabled (Debug) builds; it
# is a no-op under NDEBUG, so the proof of "no heap" is the allocation-counting tests.
target_compile_definitions(cubecorr_core PRIVATE EIGEN_NO_MALLOC)

# Ground-only truth model (integrator, force models). Never linked into the FSW image.
file(GLOB CUBECORR_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/sim/*.cpp)
if(CUBECORR_SIM_SOURCES)
  add_library(cubecorr_sim STATIC ${CUBECORR_SIM_SOURCES})
  target_include_directories(cubecorr_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/sim)
  target_link_libraries(cubecorr_sim PUBLIC cubecorr_core)
  target_compile_options(cubecorr_sim PRIVATE ${CUBECORR_FLIGHT_FLAGS})
else()  # header-only so far
  add_library(cubecorr_sim INTERFACE)
  target_include_directories(cubecorr_sim INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/sim)
  target_link_libraries(cubecorr_sim INTERFACE cubecorr_core)
endif()

if(CUBECORR_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  file(GLOB CUBECORR_BIND_SOURCES CONFIGURE_DEPENDS
       ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/bindings/*.cpp)
  pybind11_add_module(_core ${CUBECORR_BIND_SOURCES})
  target_link_libraries(_core PRIVATE cubecorr_core cubecorr_sim)
  install(TARGETS _core DESTINATION flight)
endif()

if(CUBECORR_BUILD_TESTS)
  enable_testing()
  find_package(doctest REQUIRED)
  include(doctest)
  file(GLOB CUBECORR_TEST_SOURCES CONFIGURE_DEPENDS
       ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/tests/test_*.cpp)
  add_executable(cubecorr_tests ${CUBECORR_TEST_SOURCES}
                 ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/tests/main.cpp)
  target_link_libraries(cubecorr_tests PRIVATE cubecorr_core cubecorr_sim doctest::doctest)
  # GCC 12 reports the malloc/free-based operator new replacement in main.cpp as mismatched.
  target_compile_options(cubecorr_tests PRIVATE -Wall -Wextra -Wno-mismatched-new-delete)
  # Test data in the source tree (the shipped models, ground/data/models; test_nn_corrector.cpp).
  target_compile_definitions(cubecorr_tests PRIVATE
                             CUBECORR_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  doctest_discover_tests(cubecorr_tests)
endif()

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
# Bit-exact across builds: x86 Eigen vectorises reductions and products (SSE2/AVX packets add
# in another order), so the host module parted from the scalar Cortex-M7 build at 1e-14. Off
# everywhere. PUBLIC, because fixed-size Eigen members change size and alignment with it
# (FlightSoftware: 102,496 B / align 16 vectorised, 102,488 B / align 8 not): every target
# that shares Eigen types with the core (bindings, sim, tests, cubecorr-fsw) must agree.
# Cost and measurements: docs/pil.md "Bit-exactness across builds".
target_compile_definitions(cubecorr_core PUBLIC EIGEN_DONT_VECTORIZE)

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
  # The HIL codec tests read the shared vectors tests/data/ccsds_vectors.json (nlohmann-json,
  # Debian nlohmann-json3-dev) that the Python tests also check.
  find_package(nlohmann_json 3 REQUIRED)
  target_link_libraries(cubecorr_tests PRIVATE nlohmann_json::nlohmann_json)
  target_compile_definitions(cubecorr_tests PRIVATE
                             CUBECORR_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}")
  doctest_discover_tests(cubecorr_tests)
endif()

# cubecorr-fsw: the standalone flight-software process for HIL runs (docs/hil.md). Plain C++17
# and POSIX sockets, no Python. scikit-build-core installs it into the `flight` package
# (flight/bin/cubecorr-fsw), and it is also left in the build tree (build/dev/cubecorr-fsw).
add_executable(cubecorr-fsw ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/apps/cubecorr_fsw.cpp)
target_link_libraries(cubecorr-fsw PRIVATE cubecorr_core)
target_compile_options(cubecorr-fsw PRIVATE ${CUBECORR_FLIGHT_FLAGS})
install(TARGETS cubecorr-fsw DESTINATION flight/bin)

# libFuzzer target on the packet decoder and telecommand handler (core_cpp/fuzz/). It needs
# clang (-fsanitize=fuzzer), while the rest may build with GCC, so it is compiled by its own
# clang++ command from the flight sources. On by default with the tests when clang++ exists
# (Debian package clang, in the Makefile's APT_PACKAGES); ctest then runs a short smoke run.
find_program(CUBECORR_CLANGXX NAMES clang++ clang++-16 clang++-15 clang++-14)
if(CUBECORR_BUILD_TESTS AND CUBECORR_CLANGXX)
  set(_fuzz_default ON)
else()
  set(_fuzz_default OFF)
endif()
option(CUBECORR_BUILD_FUZZ "Build the libFuzzer packet target (needs clang++)" ${_fuzz_default})
if(CUBECORR_BUILD_FUZZ)
  if(NOT CUBECORR_CLANGXX)
    message(FATAL_ERROR "CUBECORR_BUILD_FUZZ needs clang++ (apt-get install clang)")
  endif()
  set(_fuzz_dir ${CMAKE_CURRENT_BINARY_DIR}/fuzz)
  set(_fuzz_bin ${_fuzz_dir}/fuzz_packets)
  set(_fuzz_src ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/fuzz/fuzz_packets.cpp)
  get_target_property(_fuzz_eigen_inc Eigen3::Eigen INTERFACE_INCLUDE_DIRECTORIES)
  list(TRANSFORM _fuzz_eigen_inc PREPEND -I)
  set(_fuzz_flags -std=c++17 -O2 -g -fno-omit-frame-pointer -ffp-contract=off -fno-exceptions
      -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
      -DEIGEN_DONT_VECTORIZE -DEIGEN_NO_MALLOC  # the flight core's definitions (above)
      -I${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/include ${_fuzz_eigen_inc})
  # Comparison tracing (-fsanitize-coverage=trace-cmp, part of -fsanitize=fuzzer) lets the
  # fuzzer solve the packet code's magic values: APIDs, lengths, sequence counts, CRCs, mode
  # and flag bytes. In the numerical core (EKF, planner, gravity) it only traces loop counters
  # and floating-point branches no mutation can steer, and it was 64 % of the fuzzer's CPU
  # (perf, docs/hil.md "Fuzzing"). Those files keep edge coverage, ASan and UBSan.
  set(_fuzz_cmp_traced fsw_node space_packet crc16 sequence_check mode_manager status
      flight_blob crc32)
  set(_fuzz_objs)
  foreach(_src ${_fuzz_src} ${CUBECORR_CORE_SOURCES})
    get_filename_component(_name ${_src} NAME_WE)
    set(_obj ${_fuzz_dir}/obj/${_name}.o)
    set(_cov)
    if(NOT _name STREQUAL "fuzz_packets")
      list(FIND _fuzz_cmp_traced ${_name} _traced)
      if(_traced EQUAL -1)
        set(_cov -fno-sanitize-coverage=trace-cmp)
      endif()
    endif()
    add_custom_command(
      OUTPUT ${_obj}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${_fuzz_dir}/obj
      COMMAND ${CUBECORR_CLANGXX} ${_fuzz_flags} ${_cov} -MD -MF ${_obj}.d -c ${_src} -o ${_obj}
      DEPENDS ${_src}
      DEPFILE ${_obj}.d
      COMMAND_EXPAND_LISTS
      VERBATIM)
    list(APPEND _fuzz_objs ${_obj})
  endforeach()
  # The decoder-only target (core_cpp/fuzz/fuzz_decoder.cpp) links the same flight objects.
  set(_fuzz_core_objs ${_fuzz_objs})
  list(REMOVE_AT _fuzz_core_objs 0)
  set(_fuzz_dec_src ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/fuzz/fuzz_decoder.cpp)
  set(_fuzz_dec_obj ${_fuzz_dir}/obj/fuzz_decoder.o)
  set(_fuzz_dec_bin ${_fuzz_dir}/fuzz_decoder)
  add_custom_command(
    OUTPUT ${_fuzz_dec_obj}
    COMMAND ${CUBECORR_CLANGXX} ${_fuzz_flags} -MD -MF ${_fuzz_dec_obj}.d -c ${_fuzz_dec_src}
            -o ${_fuzz_dec_obj}
    DEPENDS ${_fuzz_dec_src}
    DEPFILE ${_fuzz_dec_obj}.d
    COMMAND_EXPAND_LISTS
    VERBATIM)
  add_custom_command(
    OUTPUT ${_fuzz_bin}
    COMMAND ${CUBECORR_CLANGXX} -fsanitize=fuzzer,address,undefined ${_fuzz_objs} -o ${_fuzz_bin}
    DEPENDS ${_fuzz_objs}
    COMMENT "libFuzzer target fuzz_packets (clang, ASan + UBSan)")
  add_custom_command(
    OUTPUT ${_fuzz_dec_bin}
    COMMAND ${CUBECORR_CLANGXX} -fsanitize=fuzzer,address,undefined ${_fuzz_dec_obj}
            ${_fuzz_core_objs} -o ${_fuzz_dec_bin}
    DEPENDS ${_fuzz_dec_obj} ${_fuzz_core_objs}
    COMMENT "libFuzzer target fuzz_decoder (clang, ASan + UBSan)")
  add_custom_target(fuzz_packets ALL DEPENDS ${_fuzz_bin} ${_fuzz_dec_bin})
  if(CUBECORR_BUILD_TESTS)
    # New inputs go to the first directory (in the build tree); the seed corpus is read only.
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz/corpus)
    add_test(NAME fuzz_packets_smoke
             COMMAND ${_fuzz_bin} -runs=200000 -max_total_time=10 -seed=1 -max_len=4096
                     ${CMAKE_CURRENT_BINARY_DIR}/fuzz/corpus
                     ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/fuzz/corpus)
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/fuzz/decoder_corpus)
    add_test(NAME fuzz_decoder_smoke
             COMMAND ${_fuzz_dec_bin} -runs=200000 -max_total_time=10 -seed=1 -max_len=1200
                     ${CMAKE_CURRENT_BINARY_DIR}/fuzz/decoder_corpus
                     ${CMAKE_CURRENT_SOURCE_DIR}/core_cpp/fuzz/decoder_corpus)
  endif()
endif()

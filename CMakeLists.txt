# The project's CMake builds, one source tree, three kinds of build folder:
#   native  (default)  engine and other portable libraries, the simulator,
#                      GoogleTest suites (the same files `pio test -e native`
#                      builds), benchmarks, the QEMU image's native twin
#   target             -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake: the
#                      portable firmware for the Teensy 3.1's Cortex-M4, the
#                      QEMU image and the MK20DX256 size check (tools/target.sh)
#   fuzz               -DCBLA_FUZZ=ON with clang: libFuzzer over the bus
#                      receive path (tools/fuzz.sh)
# All three compile the firmware with the flags of cmake/firmware_flags.cmake.
cmake_minimum_required(VERSION 3.16)
project(cbla LANGUAGES C CXX)

option(CBLA_FUZZ "Build the libFuzzer harness only (clang)" OFF)
if(CMAKE_CROSSCOMPILING)
  set(CBLA_TARGET_BUILD ON)
else()
  set(CBLA_TARGET_BUILD OFF)
endif()

set(CMAKE_CXX_STANDARD 17)
# compile_commands.json for clang-tidy (tools/lint.sh).
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
# The Teensy build is gnu++17 (PlatformIO's teensy31 env); the host builds ISO C++17.
set(CMAKE_CXX_EXTENSIONS ${CBLA_TARGET_BUILD})
# The target and fuzz builds set their optimisation themselves (and the fuzz
# build keeps assert()).
if(NOT CMAKE_BUILD_TYPE AND NOT CBLA_TARGET_BUILD AND NOT CBLA_FUZZ)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(CBLA_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
if(CBLA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

# Firmware code (everything under firmware/lib) is held to the embedded rules:
# warnings are errors, no stray double, no exceptions, no RTTI
# (cbla_firmware / cbla_firmware_strict, linked PRIVATE).
include(cmake/firmware_flags.cmake)
# Simulator, tests, benchmarks and tools.
set(CBLA_HOSTCODE_FLAGS -Wall -Wextra -Werror)

if(CBLA_TARGET_BUILD)
  # The image's code generation for every file, nanopb's included (the CPU
  # flags come from the toolchain file), and the Teensy platform's defines.
  add_compile_options(${CBLA_TARGET_CODEGEN_FLAGS} ${CBLA_TEENSY31_PLATFORM_CODEGEN})
  add_compile_definitions(${CBLA_TEENSY31_DEFINITIONS})
endif()

if(CBLA_FUZZ)
  # libFuzzer's coverage and the sanitizers for every file, nanopb's included.
  set(CBLA_FUZZ_SANITIZERS -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_compile_options(-g -O1 -fsanitize=fuzzer-no-link ${CBLA_FUZZ_SANITIZERS})
  add_link_options(${CBLA_FUZZ_SANITIZERS})
endif()

set(NANOPB_DIR ${CMAKE_SOURCE_DIR}/build/deps/nanopb-${CBLA_NANOPB_VERSION} CACHE PATH "nanopb runtime sources")

# Every library adds itself to this interface target; tests and tools link it.
add_library(cbla_all INTERFACE)

foreach(dir firmware/lib/support firmware/lib/cbla firmware/lib/bus firmware/lib/board firmware/lib/link)
  add_subdirectory(${dir})
endforeach()

if(CBLA_TARGET_BUILD)
  add_subdirectory(firmware/target)
elseif(CBLA_FUZZ)
  add_subdirectory(fuzz)
else()
  add_subdirectory(firmware/sim)
  add_subdirectory(firmware/target)  # the native twin of the QEMU image
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(test/native)
  add_subdirectory(bench)
endif()

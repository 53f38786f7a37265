# The firmware's warning and code-generation flags, written once for CMake:
# the native, fuzz and target (QEMU image) builds take them from the
# INTERFACE targets below. platformio.ini has to write them a second time
# (PlatformIO cannot read this file); tools/check_builds.py compares the
# two and fails `make test` when they differ.
#
# Included by CMakeLists.txt, or run as a script to print the lists for the
# check:  cmake -P cmake/firmware_flags.cmake   (one NAME=a;b;c line each)

# Every firmware file (firmware/lib, firmware/src, firmware/target), C and C++.
set(CBLA_FIRMWARE_WARNINGS -Wall -Wextra -Wdouble-promotion -Wshadow)
# CMake makes them errors everywhere; PlatformIO only in its native env (the
# Teensy core's headers warn under -Wextra).
set(CBLA_FIRMWARE_WERROR -Werror)
# C++ only: no exceptions, no RTTI (project rule).
set(CBLA_FIRMWARE_CXX_FLAGS -fno-exceptions -fno-rtti)
# The stricter conversion warnings: every firmware library but the engine's
# (bus, board, link), firmware/src and firmware/target.
set(CBLA_STRICT_WARNINGS -Wconversion -Wno-sign-conversion)

# The Teensy 3.1 build only (QEMU image; PlatformIO's teensy31 env), every
# file including nanopb: size first, and sections --gc-sections can drop.
set(CBLA_TARGET_CODEGEN_FLAGS -Os -ffunction-sections -fdata-sections)
# ... and C++ only: static locals need no guard calls (single-threaded).
set(CBLA_TARGET_CXX_FLAGS -fno-threadsafe-statics)
# What the Teensy platform (platformio/teensy@5.2.0, the version
# platformio.ini pins) adds to every file of a Cortex-M4 board besides the CPU
# flags: no unaligned loads or stores, unsuffixed floating constants in single
# precision. PlatformIO's teensy31 env gets them from the platform (so
# platformio.ini does not repeat them); the QEMU image gets them here, so it
# runs the instructions the board runs. tools/check_builds.py holds this list
# to the platform's (its TEENSY31_PLATFORM table).
set(CBLA_TEENSY31_PLATFORM_CODEGEN -mno-unaligned-access -fsingle-precision-constant)
# What the Teensy platform defines for a teensy31 board at 72 MHz.
set(CBLA_TEENSY31_DEFINITIONS __MK20DX256__ ARDUINO_TEENSY31 F_CPU=72000000L)

# nanopb: the one version of the runtime and generator every build uses, and
# the options every file must agree on (they change pb_istream_t).
set(CBLA_NANOPB_VERSION 0.4.7)
set(CBLA_NANOPB_DEFINITIONS PB_BUFFER_ONLY=1 PB_VALIDATE_UTF8=1)

set(_cbla_flag_lists CBLA_FIRMWARE_WARNINGS CBLA_FIRMWARE_WERROR CBLA_FIRMWARE_CXX_FLAGS
    CBLA_STRICT_WARNINGS CBLA_TARGET_CODEGEN_FLAGS CBLA_TARGET_CXX_FLAGS
    CBLA_TEENSY31_PLATFORM_CODEGEN CBLA_TEENSY31_DEFINITIONS CBLA_NANOPB_VERSION CBLA_NANOPB_DEFINITIONS)

if(CMAKE_SCRIPT_MODE_FILE)
  foreach(name ${_cbla_flag_lists})
    message(NOTICE "${name}=${${name}}")
  endforeach()
  return()
endif()

# cbla_firmware: what every firmware library and program links (PRIVATE).
add_library(cbla_firmware INTERFACE)
target_compile_options(cbla_firmware INTERFACE
  ${CBLA_FIRMWARE_WARNINGS} ${CBLA_FIRMWARE_WERROR}
  "$<$<COMPILE_LANGUAGE:CXX>:${CBLA_FIRMWARE_CXX_FLAGS}>")
if(CBLA_TARGET_BUILD)
  target_compile_options(cbla_firmware INTERFACE "$<$<COMPILE_LANGUAGE:CXX>:${CBLA_TARGET_CXX_FLAGS}>")
endif()
# cbla_firmware_strict: the same plus the conversion warnings.
add_library(cbla_firmware_strict INTERFACE)
target_compile_options(cbla_firmware_strict INTERFACE ${CBLA_STRICT_WARNINGS})
target_link_libraries(cbla_firmware_strict INTERFACE cbla_firmware)
# For CMakeLists that add the flags by variable (firmware/lib/cbla): the
# same options, read from the target.
set(CBLA_FIRMWARE_FLAGS "$<TARGET_PROPERTY:cbla_firmware,INTERFACE_COMPILE_OPTIONS>")

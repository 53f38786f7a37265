# Native build: engine and other portable libraries, the simulator, GoogleTest
# suites (the same files `pio test -e native` builds) and benchmarks.
# The Cortex-M4 image has its own toolchain build under firmware/target/.
cmake_minimum_required(VERSION 3.16)
project(cbla LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()

option(CBLA_SANITIZE "Build with address and undefined-behaviour sanitizers" OFF)
if(CBLA_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()

# Firmware code (everything under firmware/lib) is held to the embedded rules:
# warnings are errors, no stray double, no exceptions, no RTTI.
set(CBLA_FIRMWARE_FLAGS -Wall -Wextra -Werror -Wdouble-promotion
    -Wshadow -fno-exceptions -fno-rtti)
set(CBLA_HOSTCODE_FLAGS -Wall -Wextra -Werror)

set(NANOPB_DIR ${CMAKE_SOURCE_DIR}/build/deps/nanopb-0.4.7 CACHE PATH "nanopb runtime sources")

# Every library adds itself to this interface target; tests and tools link it.
add_library(cbla_all INTERFACE)

foreach(dir firmware/lib/cbla firmware/lib/bus firmware/lib/board firmware/lib/link firmware/sim)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

enable_testing()
find_package(GTest REQUIRED)
add_subdirectory(test/native)
add_subdirectory(bench)

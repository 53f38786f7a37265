# Toolchain file: Debian's arm-none-eabi GCC for the Teensy 3.1's MK20DX256
# (Cortex-M4, Thumb-2, no FPU: soft float), with newlib-nano. The flags here
# are the CPU's, as the Teensy platform sets them for PlatformIO's teensy31
# env; the firmware's own flags are in cmake/firmware_flags.cmake.
#   cmake -S . -B build/arm -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake
set(CMAKE_SYSTEM_NAME Generic)
set(CMAKE_SYSTEM_PROCESSOR cortex-m4)
set(CMAKE_C_COMPILER arm-none-eabi-gcc)
set(CMAKE_CXX_COMPILER arm-none-eabi-g++)
# No OS to run a test program on: try_compile builds a library instead.
set(CMAKE_TRY_COMPILE_TARGET_TYPE STATIC_LIBRARY)

set(CMAKE_C_FLAGS_INIT "-mthumb -mcpu=cortex-m4")
set(CMAKE_CXX_FLAGS_INIT "-mthumb -mcpu=cortex-m4")
# The images bring their own startup code; semihosting (rdimon) for output.
set(CMAKE_EXE_LINKER_FLAGS_INIT
  "-nostartfiles --specs=nano.specs --specs=rdimon.specs -Wl,--gc-sections")

set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)

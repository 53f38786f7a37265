# The emulated board (tools/target.sh runs and checks it).
#   target build: cbla_qemu.elf, a full cluster and then the whole board on
#                 QEMU's Cortex-M4 mps2-an386 (instruction counting), and
#                 cbla_mk20.elf, the board's portable part linked with the
#                 MK20DX256's real memory limits (the link fails if the board
#                 would not fit a Teensy 3.1)
#   native build: cbla_native_cluster, the same environment on the host; its
#                 digests must equal the image's (same actions, bit for bit)
set(env_srcs cluster_env.cpp board_env.cpp)
set(firmware_libs cbla_engine cbla_board cbla_bus cbla_link)
# The emulated board keeps its configuration in the suites' RAM store
# (test/native/support/memory_config_store.h).
set(test_support_dir ${CMAKE_SOURCE_DIR}/test/native/support)

if(NOT CBLA_TARGET_BUILD)
  add_executable(cbla_native_cluster native_main.cpp ${env_srcs})
  target_link_libraries(cbla_native_cluster PRIVATE cbla_firmware_strict ${firmware_libs})
  target_include_directories(cbla_native_cluster PRIVATE ${test_support_dir})
  return()
endif()

set(ICOUNT_SHIFT 0 CACHE STRING "QEMU -icount shift the image is calibrated for")

# One object library per file of this folder, so that cbla_image can place
# each object on the link line.
foreach(src startup semihost qemu_main mk20_main cluster_env board_env)
  add_library(target_${src} OBJECT ${src}.cpp)
  target_compile_definitions(target_${src} PRIVATE ICOUNT_SHIFT=${ICOUNT_SHIFT})
  target_link_libraries(target_${src} PRIVATE cbla_firmware_strict ${firmware_libs})
  target_include_directories(target_${src} PRIVATE ${test_support_dir})
endforeach()

# cbla_image(<name> <main> <linker script> <environment>...): the image of
# firmware/target/<main>.cpp with the given environment files.
function(cbla_image name main linker_script)
  # Objects, not archives, in the order the hand-written link had them
  # (startup, main, engine, environments, board, bus, bus service, the
  # generated messages, nanopb), so that the image is the same byte for
  # byte: of the copies of an inline function the linker keeps the first.
  set(objects $<TARGET_OBJECTS:target_startup> $<TARGET_OBJECTS:target_semihost>
    $<TARGET_OBJECTS:target_${main}> $<TARGET_OBJECTS:cbla_engine>)
  foreach(env ${ARGN})
    if(env STREQUAL "board_env")
      list(APPEND objects $<TARGET_OBJECTS:cbla_board> $<FILTER:$<TARGET_OBJECTS:cbla_bus>,EXCLUDE,cbla\\.pb\\.c>
        $<TARGET_OBJECTS:cbla_link>)
    endif()
    list(APPEND objects $<TARGET_OBJECTS:target_${env}>)
  endforeach()
  list(APPEND objects $<FILTER:$<TARGET_OBJECTS:cbla_bus>,INCLUDE,cbla\\.pb\\.c> $<TARGET_OBJECTS:cbla_nanopb>)
  add_executable(${name} ${objects})
  set_target_properties(${name} PROPERTIES SUFFIX ".elf" LINKER_LANGUAGE CXX LINK_DEPENDS
    "${CMAKE_CURRENT_SOURCE_DIR}/${linker_script};${CMAKE_CURRENT_SOURCE_DIR}/sections.ld")
  target_link_libraries(${name} PRIVATE m)
  target_link_options(${name} PRIVATE -L${CMAKE_CURRENT_SOURCE_DIR} -T${linker_script}
    -Wl,-Map=$<TARGET_FILE_DIR:${name}>/${name}.map)
endfunction()

cbla_image(cbla_qemu qemu_main mps2_an386.ld cluster_env board_env)
# The product's portable part only: without cluster_env.cpp, whose static
# bare engines have constructors (kept by .init_array) the board does not use.
cbla_image(cbla_mk20 mk20_main mk20dx256.ld board_env)
# tools/target.sh links the MK20 image on its own, to report a board that
# does not fit as such.
set_target_properties(cbla_mk20 PROPERTIES EXCLUDE_FROM_ALL ON)

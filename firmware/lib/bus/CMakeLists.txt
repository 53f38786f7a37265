# Bus protocol library (portable): frame type, identifiers, CRC, transfers,
# nanopb glue.
add_library(cbla_bus_frame INTERFACE)
target_include_directories(cbla_bus_frame INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cbla_all INTERFACE cbla_bus_frame)

# --- nanopb: runtime from Debian's source package (tools/setup.sh), code
# generated from proto/ by Debian's generator at build time into the build
# tree, so the checked-in tree never holds generated code.
if(NOT EXISTS ${NANOPB_DIR}/pb_decode.c)
  message(FATAL_ERROR "nanopb runtime not found in ${NANOPB_DIR}; run `bash tools/setup.sh` (or set -DNANOPB_DIR=...)")
endif()
find_program(NANOPB_GENERATOR nanopb_generator.py PATHS /usr/bin)
if(NOT NANOPB_GENERATOR)
  message(FATAL_ERROR "nanopb_generator.py not found; install the Debian package `nanopb` (tools/setup.sh)")
endif()

set(CBLA_PROTO_DIR ${CMAKE_SOURCE_DIR}/proto)
set(CBLA_PB_DIR ${CMAKE_CURRENT_BINARY_DIR}/nanopb_gen)
add_custom_command(
  OUTPUT ${CBLA_PB_DIR}/cbla.pb.c ${CBLA_PB_DIR}/cbla.pb.h
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CBLA_PB_DIR}
  COMMAND ${NANOPB_GENERATOR} -q --error-on-unmatched -x cbla_tables.proto -I ${CBLA_PROTO_DIR} -D ${CBLA_PB_DIR}
          -f ${CBLA_PROTO_DIR}/cbla.options ${CBLA_PROTO_DIR}/cbla.proto
  DEPENDS ${CBLA_PROTO_DIR}/cbla.proto ${CBLA_PROTO_DIR}/cbla_tables.proto ${CBLA_PROTO_DIR}/cbla.options
  COMMENT "nanopb: generating cbla.pb.c / cbla.pb.h from proto/cbla.proto"
  VERBATIM)
add_custom_target(cbla_bus_pb DEPENDS ${CBLA_PB_DIR}/cbla.pb.c ${CBLA_PB_DIR}/cbla.pb.h)

# The tables both languages share (kinds, priorities, addressing, parameter
# ids, names and ranges) are options in proto/cbla.proto; the files generated
# from them are committed (a board builds with PlatformIO alone), and every
# build fails when one of them is not what the schema gives.
set(CBLA_PYTHON ${CMAKE_SOURCE_DIR}/.venv/bin/python CACHE FILEPATH "Python with the host's packages (tools/setup.sh)")
if(NOT EXISTS ${CBLA_PYTHON})
  message(FATAL_ERROR "${CBLA_PYTHON} not found; run `bash tools/setup.sh` (or set -DCBLA_PYTHON=...)")
endif()
set(CBLA_TABLE_FILES
    ${CMAKE_SOURCE_DIR}/firmware/lib/bus/include/bus/wire_constants.h
    ${CMAKE_SOURCE_DIR}/firmware/lib/bus/include/bus/wire_kinds.h
    ${CMAKE_SOURCE_DIR}/firmware/lib/cbla/include/cbla/param_ids.h
    ${CMAKE_SOURCE_DIR}/host/cbla/bus/wire_tables.py)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/wire_tables.checked
  COMMAND ${CBLA_PYTHON} ${CMAKE_SOURCE_DIR}/tools/gen_wire_tables.py --check
  COMMAND ${CMAKE_COMMAND} -E touch ${CMAKE_CURRENT_BINARY_DIR}/wire_tables.checked
  DEPENDS ${CBLA_PROTO_DIR}/cbla.proto ${CBLA_PROTO_DIR}/cbla_tables.proto ${CMAKE_SOURCE_DIR}/tools/gen_wire_tables.py
          ${CBLA_TABLE_FILES}
  COMMENT "checking the generated wire tables against proto/cbla.proto"
  VERBATIM)
add_custom_target(cbla_wire_tables_check DEPENDS ${CMAKE_CURRENT_BINARY_DIR}/wire_tables.checked)

# Buffer-only streams (no callbacks anywhere) and UTF-8 checks on strings, as
# Google's runtime on the host does. PUBLIC: pb.h's structs depend on them.
add_library(cbla_nanopb STATIC ${NANOPB_DIR}/pb_common.c ${NANOPB_DIR}/pb_encode.c ${NANOPB_DIR}/pb_decode.c)
target_include_directories(cbla_nanopb SYSTEM PUBLIC ${NANOPB_DIR})
target_compile_definitions(cbla_nanopb PUBLIC PB_BUFFER_ONLY=1 PB_VALIDATE_UTF8=1)
# Third-party code: warnings stay on but do not fail the build.
target_compile_options(cbla_nanopb PRIVATE -Wall)

file(GLOB bus_srcs ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(cbla_bus STATIC ${bus_srcs} ${CBLA_PB_DIR}/cbla.pb.c)
add_dependencies(cbla_bus cbla_bus_pb cbla_wire_tables_check)
# the engine compiles cbla/param_ids.h: checked before it is used
add_dependencies(cbla_engine cbla_wire_tables_check)
target_include_directories(cbla_bus PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include ${CBLA_PB_DIR})
# The engine's capacities and parameter table (cbla/limits.h,
# cbla/param_ids.h), for the static_asserts that tie the schema's bounds to
# the engine: declared as the dependency it is (library.json too).
target_link_libraries(cbla_bus PUBLIC cbla_bus_frame cbla_nanopb PRIVATE cbla_engine cbla_support cbla_firmware_strict)
target_link_libraries(cbla_all INTERFACE cbla_bus)

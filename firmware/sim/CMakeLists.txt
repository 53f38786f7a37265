# Native-only code: physical models, the simulated bus and socketcand server,
# the scenario runner and the cbla-sim executable.
file(GLOB physics_srcs ${CMAKE_CURRENT_SOURCE_DIR}/physics/*.cpp)
add_library(cbla_physics STATIC ${physics_srcs})
target_include_directories(cbla_physics PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(cbla_physics PRIVATE ${CBLA_HOSTCODE_FLAGS} -Wdouble-promotion)
target_link_libraries(cbla_physics PUBLIC cbla_engine)
target_link_libraries(cbla_all INTERFACE cbla_physics)

file(GLOB simbus_srcs ${CMAKE_CURRENT_SOURCE_DIR}/simbus/*.cpp)
find_package(Threads REQUIRED)
add_library(cbla_simbus STATIC ${simbus_srcs})
target_include_directories(cbla_simbus PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(cbla_simbus PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_link_libraries(cbla_simbus PUBLIC cbla_bus_frame Threads::Threads)
# cbla::Prng is header-only: take the engine's include path without linking it.
target_include_directories(cbla_simbus PUBLIC $<TARGET_PROPERTY:cbla_engine,INTERFACE_INCLUDE_DIRECTORIES>)
target_link_libraries(cbla_all INTERFACE cbla_simbus)

add_subdirectory(app)
# Small native tools (socketcand test server).
add_subdirectory(tools)

# The native stand-in of the Teensy API (Arduino.h, FlexCAN_T4.h, Wire.h,
# avr/eeprom.h) for the entry point's suite (test/native/test_teensy); not in
# cbla_all: nothing else may see an Arduino.h.
add_library(cbla_teensy_standin STATIC ${CMAKE_CURRENT_SOURCE_DIR}/teensy_standin/src/standin.cpp)
target_include_directories(cbla_teensy_standin PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/teensy_standin/include)
target_compile_options(cbla_teensy_standin PRIVATE ${CBLA_HOSTCODE_FLAGS} -Wdouble-promotion)
target_link_libraries(cbla_teensy_standin PUBLIC cbla_physics cbla_simbus cbla_bus_frame)

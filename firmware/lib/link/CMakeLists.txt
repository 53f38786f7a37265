# Board-side bus service (portable): requests, replies, telemetry, heartbeat,
# IR sharing and stored configuration between board::Board and the bus.
file(GLOB link_srcs ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(cbla_link STATIC ${link_srcs})
target_include_directories(cbla_link PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cbla_link PRIVATE cbla_firmware_strict)
target_link_libraries(cbla_link PUBLIC cbla_engine cbla_board cbla_bus)
target_link_libraries(cbla_all INTERFACE cbla_link)

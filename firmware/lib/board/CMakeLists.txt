# Board application (portable): Hal interface, node adapters, synchronisation
# groups, safety limits, runtime configuration.
file(GLOB board_srcs ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(cbla_board STATIC ${board_srcs})
target_include_directories(cbla_board PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cbla_board PRIVATE cbla_firmware_strict)
target_link_libraries(cbla_board PUBLIC cbla_engine)
target_link_libraries(cbla_all INTERFACE cbla_board)

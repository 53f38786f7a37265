# The portable CBLA engine: no Arduino, no heap, no exceptions.
file(GLOB engine_srcs ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(cbla_engine STATIC ${engine_srcs})
target_include_directories(cbla_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(cbla_engine PRIVATE ${CBLA_FIRMWARE_FLAGS})
target_link_libraries(cbla_all INTERFACE cbla_engine)

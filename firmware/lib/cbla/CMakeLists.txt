# The portable CBLA engine: no Arduino, no heap, no exceptions. Its linear
# model is solved with Eigen (header-only): Debian's libeigen3-dev here,
# ArduinoEigen in the PlatformIO builds (platformio.ini).
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
file(GLOB engine_srcs ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(cbla_engine STATIC ${engine_srcs})
target_include_directories(cbla_engine PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_options(cbla_engine PRIVATE ${CBLA_FIRMWARE_FLAGS})
# PRIVATE: only src/linear_model.cpp includes Eigen; no public header does.
target_link_libraries(cbla_engine PRIVATE Eigen3::Eigen)
# support/invariant.h is included by a public header (region_tree.h).
target_link_libraries(cbla_engine PUBLIC cbla_support)
target_link_libraries(cbla_all INTERFACE cbla_engine)

# Support headers every firmware library may use (header-only): the
# invariant check (support/invariant.h).
add_library(cbla_support INTERFACE)
target_include_directories(cbla_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(cbla_all INTERFACE cbla_support)

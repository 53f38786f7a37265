# One GoogleTest executable per PlatformIO suite folder test_<suite>/, with
# the main both builds share (gtest_main.cpp; PlatformIO compiles a suite's
# parent-folder sources into it).
file(GLOB suites LIST_DIRECTORIES true RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/test_*)
include(GoogleTest)
foreach(suite ${suites})
  if(IS_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/${suite})
    file(GLOB srcs ${CMAKE_CURRENT_SOURCE_DIR}/${suite}/*.cpp)
    add_executable(${suite} ${srcs} ${CMAKE_CURRENT_SOURCE_DIR}/gtest_main.cpp)
    target_compile_options(${suite} PRIVATE ${CBLA_HOSTCODE_FLAGS} -Wdouble-promotion)
    target_compile_definitions(${suite} PRIVATE CBLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
    target_link_libraries(${suite} PRIVATE cbla_all GTest::gtest)
    if(suite STREQUAL "test_teensy")
      # The Teensy entry point (firmware/src, included by the suite's
      # firmware_*.cpp) on the native stand-in of the Teensy API.
      target_link_libraries(${suite} PRIVATE cbla_teensy_standin cbla_link)
    endif()
    gtest_discover_tests(${suite} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
  endif()
endforeach()

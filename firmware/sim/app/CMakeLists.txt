# The simulator: scenario loader + runner (library, also used by the
# benchmark) and the cbla-sim executable.
# sim.cpp is the run loop; each output of the run folder has its own writer.
add_library(cbla_simapp STATIC scenario.cpp sim.cpp run_folder.cpp endpoint.cpp node_stats.cpp steps_writer.cpp
  bus_log.cpp tree_json.cpp summary.cpp)
target_include_directories(cbla_simapp PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_compile_options(cbla_simapp PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_link_libraries(cbla_simapp PUBLIC cbla_link cbla_board cbla_physics cbla_engine cbla_bus cbla_simbus)
target_link_libraries(cbla_all INTERFACE cbla_simapp)

add_executable(cbla-sim main.cpp)
target_compile_options(cbla-sim PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_compile_definitions(cbla-sim PRIVATE CBLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
target_link_libraries(cbla-sim PRIVATE cbla_simapp)
set_target_properties(cbla-sim PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})

# Benchmarks: each prints figures as `name=value unit`, one per line.
file(GLOB benches ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(b ${benches})
  get_filename_component(name ${b} NAME_WE)
  add_executable(${name} ${b})
  target_compile_options(${name} PRIVATE ${CBLA_HOSTCODE_FLAGS})
  target_compile_definitions(${name} PRIVATE CBLA_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
  target_link_libraries(${name} PRIVATE cbla_all)
endforeach()

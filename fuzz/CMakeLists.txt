# libFuzzer harness over the bus receive path (tools/fuzz.sh): the bus
# library and nanopb as the firmware builds them, instrumented.
add_executable(fuzz_bus_rx fuzz_bus_rx.cpp)
target_compile_options(fuzz_bus_rx PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_link_options(fuzz_bus_rx PRIVATE -fsanitize=fuzzer)
target_link_libraries(fuzz_bus_rx PRIVATE cbla_bus)

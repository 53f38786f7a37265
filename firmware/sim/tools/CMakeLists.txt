# socketcand_testserver: a SimBus paced in real time with one synthetic
# talker, served over socketcand for python-can end-to-end tests.
add_executable(socketcand_testserver socketcand_testserver.cpp)
target_compile_options(socketcand_testserver PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_link_libraries(socketcand_testserver PRIVATE cbla_simbus)

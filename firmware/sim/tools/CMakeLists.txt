# socketcand_testserver: a SimBus paced in real time with one synthetic
# talker, served over socketcand for python-can end-to-end tests.
add_executable(socketcand_testserver socketcand_testserver.cpp)
target_compile_options(socketcand_testserver PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_link_libraries(socketcand_testserver PRIVATE cbla_simbus)

# light_curve: the Protocell light path's reading against duty (mean and
# standard deviation), the source of docs/physics.md's response figure.
add_executable(light_curve light_curve.cpp)
target_compile_options(light_curve PRIVATE ${CBLA_HOSTCODE_FLAGS})
target_link_libraries(light_curve PRIVATE cbla_physics)

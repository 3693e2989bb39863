# mugshot::proto - the generated messages and gRPC stubs, built once and
# linked by the server, the client and the tests.
set(MUGSHOT_PROTO ${CMAKE_CURRENT_SOURCE_DIR}/mugshot.proto)
set(GEN ${CMAKE_CURRENT_BINARY_DIR}/mugshot/v1)
set(MUGSHOT_PROTO_SRCS ${GEN}/mugshot.pb.cc ${GEN}/mugshot.grpc.pb.cc)
set(MUGSHOT_PROTO_HDRS ${GEN}/mugshot.pb.h ${GEN}/mugshot.grpc.pb.h)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

add_custom_command(
  OUTPUT ${MUGSHOT_PROTO_SRCS} ${MUGSHOT_PROTO_HDRS}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN}
  COMMAND protobuf::protoc
    --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
    --cpp_out=${GEN}
    --grpc_out=${GEN}
    --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN}
    ${MUGSHOT_PROTO}
  DEPENDS ${MUGSHOT_PROTO}
  COMMENT "Generating C++ from mugshot.proto")

add_library(mugshot_proto ${MUGSHOT_PROTO_SRCS})
add_library(mugshot::proto ALIAS mugshot_proto)
target_include_directories(mugshot_proto SYSTEM PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_BINARY_DIR}>)
target_link_libraries(mugshot_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)

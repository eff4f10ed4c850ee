// service/grpc_service.cc: to come.

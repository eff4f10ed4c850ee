// service/http_server.cc: to come.

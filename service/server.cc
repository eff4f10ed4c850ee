// service/server.cc: to come.

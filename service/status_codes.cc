// service/status_codes.cc: to come.

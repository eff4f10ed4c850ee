// service/session.cc: to come.

// service/session_validate.cc: to come.

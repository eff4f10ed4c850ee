// service/identify_request.cc: to come.

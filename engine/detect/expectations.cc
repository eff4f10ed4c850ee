// engine/detect/expectations.cc: to come.

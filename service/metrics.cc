// service/metrics.cc: to come.

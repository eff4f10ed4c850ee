// clients/cpp/load_generator.cc: to come.

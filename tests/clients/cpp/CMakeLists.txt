# tests/clients/cpp: targets to come.

# tests/service: targets to come.

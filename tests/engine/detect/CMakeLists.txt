# tests/engine/detect: targets to come.

# tests/engine/evidence: targets to come.

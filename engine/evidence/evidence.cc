// engine/evidence/evidence.cc: to come.

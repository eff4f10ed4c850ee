# engine/evidence: targets to come.

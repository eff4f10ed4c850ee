# engine/detect: targets to come.

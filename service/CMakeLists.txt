# service: targets to come.

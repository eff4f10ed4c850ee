# clients/cpp: targets to come.

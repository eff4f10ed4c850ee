# Filled in by the folder's owner: explicit sources and dependencies.

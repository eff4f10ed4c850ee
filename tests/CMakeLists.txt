# Mirrors the source tree; each folder lists its own tests.
add_subdirectory(engine)
add_subdirectory(sim)
add_subdirectory(service)
add_subdirectory(clients)
add_subdirectory(deploy)

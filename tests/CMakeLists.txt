# Mirrors the source tree; each folder lists its own tests.
add_subdirectory(common)
add_subdirectory(engine)
add_subdirectory(sim)
add_subdirectory(service)
add_subdirectory(clients)
add_subdirectory(deploy)

# Every include of the project's own headers points down the layers
# (scripts/check_layering.py, docs/architecture.md).
add_test(NAME layering_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/layering_test.py -v)

# The Python client (clients/python): its stubs generated from proto/ into
# the build tree (never into the sources), then its unittest modules run
# with Debian's python3 against a live wentwrongd on the shipped models/.
find_program(WENTWRONG_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(WENTWRONG_GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(WENTWRONG_PYTHON3)
  execute_process(
    COMMAND ${WENTWRONG_PYTHON3} -c "import grpc, google.protobuf"
    RESULT_VARIABLE python_modules_missing OUTPUT_QUIET ERROR_QUIET)
endif()
if(NOT WENTWRONG_PYTHON3 OR NOT WENTWRONG_GRPC_PYTHON_PLUGIN
   OR python_modules_missing)
  message(WARNING "The Python client's tests are left out: /usr/bin/python3 "
    "with grpc and google.protobuf, or grpc_python_plugin, is missing "
    "(scripts/install-deps.sh installs them)")
  return()
endif()

set(package_dir ${PROJECT_SOURCE_DIR}/clients/python)
set(stub_dir ${CMAKE_CURRENT_BINARY_DIR}/stubs)
set(stubs ${stub_dir}/wentwrong/__init__.py ${stub_dir}/wentwrong/v1/__init__.py)
set(protos "")
foreach(name ${WENTWRONG_PROTOS})
  list(APPEND protos ${WENTWRONG_PROTO_DIR}/wentwrong/v1/${name}.proto)
  list(APPEND stubs ${stub_dir}/wentwrong/v1/${name}_pb2.py)
endforeach()
foreach(name ${WENTWRONG_GRPC_PROTOS})
  list(APPEND stubs ${stub_dir}/wentwrong/v1/${name}_pb2_grpc.py)
endforeach()
add_custom_command(
  OUTPUT ${stubs}
  COMMAND ${WENTWRONG_PYTHON3} ${package_dir}/build_stubs.py
    --proto-dir ${WENTWRONG_PROTO_DIR} --protoc $<TARGET_FILE:protobuf::protoc>
    --grpc-plugin ${WENTWRONG_GRPC_PYTHON_PLUGIN} --out ${stub_dir}
  DEPENDS ${package_dir}/build_stubs.py ${protos} protobuf::protoc
  COMMENT "Generating the Python stubs of proto/wentwrong/v1/*.proto")
add_custom_target(wentwrong_python_stubs ALL DEPENDS ${stubs})
# The tests start the real server: building the stubs builds it too.
if(TARGET wentwrongd)
  add_dependencies(wentwrong_python_stubs wentwrongd)
endif()

foreach(module dataset requests client example install retry failover
               security)
  add_test(NAME PythonClient.${module}
    COMMAND ${CMAKE_COMMAND} -E env
      PYTHONPATH=${package_dir}/src:${stub_dir}
      PYTHONDONTWRITEBYTECODE=1
      WENTWRONG_SOURCE_DIR=${PROJECT_SOURCE_DIR}
      WENTWRONGD=$<TARGET_FILE:wentwrongd>
      ${WENTWRONG_PYTHON3} -m unittest test_${module}
    WORKING_DIRECTORY ${package_dir}/tests)
endforeach()

# The deployment's checks (Dockerfile, deploy/): Python unittest scripts run
# by Debian's python3 against this build's wentwrongd and wentwrong and the
# tools install-deps.sh installs (nginx, promtool, yamllint, kubectl). No
# container engine is needed, but by the image test, which runs the built
# image and skips (exit 77) when no engine or no image of this tree is
# there (tests/deploy/image_test.py). Each script is one ctest test.
set(WW_DEPLOY_TESTS container compose k8s metrics nginx failover image)
foreach(name ${WW_DEPLOY_TESTS})
  add_test(NAME deploy_${name}_test
    COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/${name}_test.py -v
    WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR})
  set_tests_properties(deploy_${name}_test PROPERTIES
    ENVIRONMENT "DEPLOY_TEST_SOURCE_DIR=${PROJECT_SOURCE_DIR};DEPLOY_TEST_BUILD_DIR=${PROJECT_BINARY_DIR}"
    TIMEOUT 180)
endforeach()
set_tests_properties(deploy_image_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)

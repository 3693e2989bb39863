# Offline validation of deploy/k8s, deploy/compose.yaml and deploy/Containerfile
# (no Kubernetes schema validator is packaged for Debian 12; see the script).
find_package(Python3 COMPONENTS Interpreter)
if(NOT Python3_Interpreter_FOUND)
  message(STATUS "python3 not found: deploy manifest tests disabled")
  return()
endif()
execute_process(COMMAND ${Python3_EXECUTABLE} -c "import yaml"
                RESULT_VARIABLE _mugshot_no_yaml OUTPUT_QUIET ERROR_QUIET)
if(_mugshot_no_yaml)
  message(STATUS "python3-yaml missing (deploy/setup-debian.sh installs it): "
                 "deploy manifest tests disabled")
  return()
endif()

set(_validate ${CMAKE_CURRENT_SOURCE_DIR}/validate_manifests.py)
# The flags the manifests pass must exist in the mugshotd built here.
add_test(NAME DeployManifests.Validate
         COMMAND ${Python3_EXECUTABLE} ${_validate} --repo ${CMAKE_SOURCE_DIR}
                 --mugshotd $<TARGET_FILE:mugshotd>)
add_test(NAME DeployManifests.SelfTest
         COMMAND ${Python3_EXECUTABLE} ${_validate} --repo ${CMAKE_SOURCE_DIR}
                 --self-test)
set_tests_properties(DeployManifests.Validate DeployManifests.SelfTest
                     PROPERTIES TIMEOUT 120 LABELS deploy)

# The measurement scripts, run on the sample data: what they print is checked against the run manifests.
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME ScriptsSeedsOnDesk
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/seeds_test.py
          ${PROJECT_SOURCE_DIR}/scripts/seeds $<TARGET_FILE:recon>
          ${PROJECT_SOURCE_DIR}/sample_data/rgbd_dataset_freiburg1_desk_9frames ${CMAKE_CURRENT_BINARY_DIR}/seeds_work)
set_tests_properties(ScriptsSeedsOnDesk PROPERTIES TIMEOUT 600)
add_test(NAME ScriptsAccuracyOnSample
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/accuracy_test.py
          ${PROJECT_SOURCE_DIR}/scripts/accuracy $<TARGET_FILE:recon>
          ${PROJECT_SOURCE_DIR}/sample_data ${CMAKE_CURRENT_BINARY_DIR}/accuracy_work)
set_tests_properties(ScriptsAccuracyOnSample PROPERTIES TIMEOUT 600)

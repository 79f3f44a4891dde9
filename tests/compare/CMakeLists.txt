# recon compare: the --fail-on grammar, ingredients, geometry (with glTF / OctoMap files written by
# the test through tinygltf and OctoMap themselves) and comparisons of real runs made with build/recon.
find_package(TinyGLTF REQUIRED)
find_package(octomap REQUIRED)
recon_add_test(compare_test SOURCES compare_test.cc
  DEPS recon_compare recon_e2e_support TinyGLTF::TinyGLTF ${OCTOMAP_LIBRARIES})
target_include_directories(compare_test SYSTEM PRIVATE ${OCTOMAP_INCLUDE_DIRS})

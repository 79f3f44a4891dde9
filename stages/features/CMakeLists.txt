# The algorithms are their own library so that they and their tests build without the runner.
recon_add_module(stage_features_core
  SOURCES orb_features.cc
  PUBLIC_DEPS recon_config recon_core opencv_core Eigen3::Eigen
  PRIVATE_DEPS opencv_features2d opencv_imgproc fmt::fmt)

# The keyframe cloud. PCL stays inside cloud_pcl_reference.cc: the PCL classes the steps are
# tested against (cloud_steps.h) and cloud.backend 'pcl'. It is its own shared library beside the
# recon binary, loaded only when that backend runs (cloud_pcl_backend.h): linked into every process,
# PCL's relocations took ~55 ms of each start.
recon_add_module(stage_cloud_core
  SOURCES cloud_features.cc cloud_fpfh.cc cloud_pcl_backend.cc
  PUBLIC_DEPS recon_config recon_core opencv_core Eigen3::Eigen
  PRIVATE_DEPS recon_xxhash fmt::fmt ${CMAKE_DL_LIBS})
add_library(recon_pcl SHARED cloud_pcl_reference.cc)
target_include_directories(recon_pcl PUBLIC ${PROJECT_SOURCE_DIR})
target_include_directories(recon_pcl SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(recon_pcl PRIVATE ${PCL_DEFINITIONS})
target_compile_options(recon_pcl PRIVATE ${RECON_WARNINGS})
target_link_libraries(recon_pcl PUBLIC opencv_core Eigen3::Eigen PRIVATE ${PCL_LIBRARIES})
set_target_properties(recon_pcl PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
# sqrt without errno and selects without trap checks, so that the FPFH pair loop vectorises (baseline
# SSE2, no ISA flags). Neither changes a result: no reassociation, no contraction, no fast-math.
target_compile_options(stage_cloud_core PRIVATE -fno-math-errno -fno-trapping-math)

recon_add_module(stage_features
  SOURCES cloud_stage.cc features_stage.cc
  PUBLIC_DEPS stage_features_core stage_cloud_core recon_stage stage_decode stage_depth_filter
  PRIVATE_DEPS fmt::fmt)

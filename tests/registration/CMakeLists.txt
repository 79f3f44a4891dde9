recon_add_test(matching_test LABELS fast SOURCES matching_test.cc matching_support.cc
  DEPS stage_registration_core stage_decode recon_eval opencv_imgcodecs opencv_imgproc opencv_calib3d)
recon_add_test(ransac_test LABELS fast SOURCES rigid_ransac_test.cc imu_prediction_test.cc DEPS stage_registration_core recon_synth)
recon_add_test(register_2d_test LABELS fast SOURCES register_2d_test.cc pose_refinement_test.cc DEPS stage_registration)
recon_add_test(false_match_test LABELS fast SOURCES false_match_test.cc DEPS stage_registration_core stage_depth_filter_core recon_synth)
recon_add_test(icp_test LABELS fast SOURCES icp_test.cc DEPS stage_registration_3d)
recon_add_test(global_registration_test LABELS fast SOURCES global_registration_test.cc global_registration_support.cc
  DEPS stage_registration_3d)
recon_add_test(imu_fusion_unit_test LABELS fast SOURCES imu_fusion_unit_test.cc DEPS stage_registration recon_synth)
recon_add_test(combine_calibration_test LABELS fast SOURCES combine_calibration_test.cc DEPS stage_registration)
# Matching and global registration on fr3/teddy against its ground truth (label shared: only with ../shared).
recon_add_shared_test(registration_shared_test
  SOURCES matching_teddy_test.cc matching_support.cc global_registration_teddy_test.cc global_registration_support.cc
  DEPS stage_registration_core stage_registration_3d stage_decode recon_eval opencv_imgcodecs opencv_imgproc opencv_calib3d)

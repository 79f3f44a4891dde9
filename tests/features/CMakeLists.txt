# features_test and cloud_features_test run the frame checks (orb_frame_checks.cc, cloud_frame_checks.cc)
# on the repository's sample_data; features_shared_test (label shared, only with ../shared) runs
# them on fr3/teddy, with teddy's own thresholds.
recon_add_test(features_test LABELS fast SOURCES orb_features_test.cc orb_frame_checks.cc features_test_frames.cc
  DEPS stage_features_core stage_decode opencv_imgcodecs opencv_features2d opencv_imgproc opencv_calib3d)
recon_add_test(cloud_features_test LABELS fast SOURCES cloud_features_test.cc cloud_frame_checks.cc features_test_frames.cc
  DEPS stage_cloud_core stage_decode recon_pcl opencv_imgcodecs opencv_imgproc opencv_calib3d)
recon_add_shared_test(features_shared_test
  SOURCES orb_features_teddy_test.cc cloud_features_teddy_test.cc orb_frame_checks.cc cloud_frame_checks.cc
          features_test_frames.cc
  DEPS stage_features_core stage_cloud_core stage_decode recon_pcl opencv_imgcodecs opencv_features2d opencv_imgproc opencv_calib3d)

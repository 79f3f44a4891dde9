recon_add_test(depth_filter_test LABELS fast
  SOURCES depth_filter_test.cc depth_filter_contract_test.cc synthetic_depth.cc reference_filter.cc
  DEPS stage_depth_filter_core TBB::tbb opencv_core Eigen3::Eigen)

recon_add_test(imu_test LABELS fast SOURCES imu_test.cc voting_test.cc accel_alignment_test.cc DEPS stage_imu recon_synth)

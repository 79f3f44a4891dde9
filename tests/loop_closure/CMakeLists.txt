recon_add_test(vocabulary_test LABELS fast SOURCES vocabulary_test.cc vocabulary_scenes.cc
  DEPS stage_loop_closure_core stage_features_core opencv_imgcodecs)
# The vocabulary trained on fr3/teddy (label shared: only with ../shared).
recon_add_shared_test(vocabulary_shared_test SOURCES vocabulary_teddy_test.cc vocabulary_scenes.cc
  DEPS stage_loop_closure_core stage_features_core opencv_imgcodecs)
# Loop acceptance: the single-candidate rules and the consistency tests (PCM), checked against the
# optimiser's covariance composition and on noise drawn from the covariances themselves.
recon_add_test(loop_acceptance_test LABELS fast SOURCES loop_acceptance_test.cc DEPS stage_loop_closure stage_optimisation)

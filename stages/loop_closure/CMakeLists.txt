# Appearance retrieval: the vocabulary tree and the inverted-file database (no runner, no PCL).
recon_add_module(stage_loop_closure_core
  SOURCES vocabulary.cc vocabulary_io.cc bow_database.cc
  PUBLIC_DEPS recon_core recon_config opencv_core
  PRIVATE_DEPS fmt::fmt)

recon_add_module(stage_loop_closure
  SOURCES loop_closure_stage.cc loop_closure_verdicts.cc loop_acceptance.cc loop_consistency.cc
  PUBLIC_DEPS stage_loop_closure_core stage_registration recon_stage
  PRIVATE_DEPS fmt::fmt)

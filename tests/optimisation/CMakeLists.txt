recon_add_test(optimiser_test LABELS fast SOURCES optimiser_test.cc rigid_placement_test.cc DEPS stage_optimisation_core)
recon_add_test(optimisation_span_test LABELS fast SOURCES span_test.cc DEPS stage_optimisation)

recon_add_test(eval_test LABELS fast SOURCES eval_test.cc association_test.cc estimate_source_test.cc map_frame_test.cc DEPS recon_eval)
recon_add_shared_test(eval_shared_test SOURCES eval_agreement_test.cc DEPS recon_eval recon_core)

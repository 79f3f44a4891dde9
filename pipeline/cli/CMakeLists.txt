add_executable(recon main.cc cmd_eval.cc cmd_inspect.cc cmd_run.cc cmd_localize.cc cmd_synth.cc cmd_report.cc)
target_compile_options(recon PRIVATE ${RECON_WARNINGS})
target_link_libraries(recon PRIVATE recon_pipeline recon_manifest recon_eval recon_synth CLI11::CLI11
                                    nlohmann_json::nlohmann_json)
target_link_libraries(recon PRIVATE recon_report)
target_sources(recon PRIVATE cmd_compare.cc cmd_batch.cc cmd_gc.cc cmd_overlay.cc)
target_link_libraries(recon PRIVATE stage_decode opencv_imgproc)
target_link_libraries(recon PRIVATE recon_compare)
set_target_properties(recon PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
# cloud.backend 'pcl' loads librecon_pcl.so from beside the binary (stages/features/cloud_pcl_backend.h).
add_dependencies(recon recon_pcl)

# Benchmarks (Google Benchmark); built with the project, run by hand or by scripts/bench, never by CTest.
if(RECON_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_executable(frontend_bench frontend_bench.cc)
  target_compile_options(frontend_bench PRIVATE ${RECON_WARNINGS})
  target_link_libraries(frontend_bench PRIVATE stage_registration_core recon_eval recon_test_support opencv_imgcodecs
                        opencv_calib3d benchmark::benchmark)
endif()
if(RECON_BUILD_BENCHMARKS)
  add_executable(cloud_bench cloud_bench.cc)
  target_compile_options(cloud_bench PRIVATE ${RECON_WARNINGS})
  target_link_libraries(cloud_bench PRIVATE stage_registration_3d recon_pcl recon_eval recon_test_support opencv_imgcodecs
                        benchmark::benchmark)
endif()
if(RECON_BUILD_BENCHMARKS)
  add_executable(pose_graph_bench pose_graph_bench.cc)
  target_compile_options(pose_graph_bench PRIVATE ${RECON_WARNINGS})
  target_link_libraries(pose_graph_bench PRIVATE stage_optimisation_core benchmark::benchmark)
endif()
# ---- export_bench: TSDF integration and marching cubes (stage_export_mesh) ----------------------
if(RECON_BUILD_BENCHMARKS)
  add_executable(export_bench export_bench.cc)
  target_compile_options(export_bench PRIVATE ${RECON_WARNINGS})
  target_link_libraries(export_bench PRIVATE stage_export_mesh recon_eval recon_test_support opencv_imgcodecs
                        benchmark::benchmark)
endif()
# ---- end export_bench ----------------------------------------------------------------------------
# ---- export_bench, OctoMap part: BM_OctoMapInsert (stage_export_writers) -------------------------
if(RECON_BUILD_BENCHMARKS)
  target_link_libraries(export_bench PRIVATE stage_export_writers)
endif()
# ---- end export_bench, OctoMap part ---------------------------------------------------------------
# ---- io_bench: the cache's depth encoding and file reading (recon_core) --------------------------
if(RECON_BUILD_BENCHMARKS)
  add_executable(io_bench io_bench.cc)
  target_compile_options(io_bench PRIVATE ${RECON_WARNINGS})
  target_link_libraries(io_bench PRIVATE recon_core recon_test_support opencv_imgcodecs benchmark::benchmark)
endif()

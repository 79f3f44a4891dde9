recon_add_module(stage_decode
  SOURCES decode_options.cc decode_stage.cc frame_decoder.cc imu_reader.cc sensor_presets.cc session_reader.cc
          session_yaml.cc stereo.cc stereo_session.cc
  PUBLIC_DEPS recon_stage recon_config opencv_core
  PRIVATE_DEPS opencv_imgproc opencv_calib3d opencv_features2d yaml-cpp nlohmann_json::nlohmann_json)

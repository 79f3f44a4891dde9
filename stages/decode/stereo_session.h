// Reading stereo session folders (part of ReadSession): the plain layout (left/ right/ times.txt
// calib.yaml) and EuRoC / ASL (mav0/cam0, mav0/cam1, sensor.yaml, optional imu0 and ground truth).
#pragma once

#include <filesystem>
#include <vector>

#include "stages/decode/session.h"

namespace recon {

// True when `dir` looks like an EuRoC / ASL recording: it holds mav0/ (or is mav0, with cam0/ and cam1/).
bool IsEurocFolder(const std::filesystem::path& dir);
// True when `dir` holds left/ and right/ image folders.
bool IsPlainStereoFolder(const std::filesystem::path& dir);

// Reads a stereo session of format s->format ("stereo" or "euroc"): every frame pair in time order
// into `frames`, the rig (rectified) into s->stereo and s->intrinsics; for EuRoC also the IMU and the
// ground truth, already in the rectified left camera. Throws InputError naming file:line and key.
void ReadStereoSession(const std::filesystem::path& dir, const DecodeOptions& options, SessionInfo* s,
                       std::vector<FrameRecord>* frames);

// Moves what a stereo session's files give in the recorded left camera (cam_from_imu, ground-truth
// poses) into the rectified left camera decode outputs (a rotation about the same centre).
void MoveIntoRectifiedCamera(SessionInfo* s);

}  // namespace recon

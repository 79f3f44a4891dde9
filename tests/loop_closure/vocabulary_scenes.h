// Real scenes for the vocabulary tests: ORB descriptors of TUM colour images, the fr3/cabinet loop
// queried through a BoW database, and helpers shared by vocabulary_test.cc (sample_data) and
// vocabulary_teddy_test.cc (fr3/teddy from ../shared, label shared).
#pragma once

#include <opencv2/core.hpp>

#include <chrono>
#include <filesystem>
#include <string>
#include <vector>

#include "stages/loop_closure/vocabulary.h"

namespace recon::test {

int Hamming(const uint8_t* a, const uint8_t* b);  // bits, 32-byte descriptors
double Seconds(std::chrono::steady_clock::time_point since);

std::filesystem::path CabinetDir();  // sample_data: fr3/cabinet, 58 keyframes (a loop)
std::filesystem::path DeskDir();     // sample_data: fr1/desk, 9 frames
std::filesystem::path TeddyDir();    // ../shared: fr3/teddy, 200 frames (shared executables only)

// ORB descriptors (default OrbOptions, no depth) of every `stride`-th colour image of dir/`list`
// (associations.txt or rgb.txt: the first two fields are the timestamp and the colour image). A
// missing image fails the test and gives no images.
std::vector<cv::Mat> SceneDescriptors(const std::filesystem::path& dir, const std::string& list, int stride);

// Mean Hamming distance, bits, from each descriptor to the centre of its word.
double MeanDistanceToWord(const Vocabulary& v, const std::vector<cv::Mat>& images);

constexpr int kNeighbourhood = 5;  // keyframes within +-5 of the query are not loop candidates

// The cabinet keyframes' bags of words with `vocabulary`: every keyframe queries a database of
// all keyframes (it must find itself first, score ~1), then of those outside its neighbourhood.
// Returns, for each of keyframes 50..57, the rank (1-based) of the first early keyframe (0..5) in
// its top 3, 0 when none is. Keyframes 53-57 are within 0.5 m and 11 deg of keyframe 0
// (groundtruth.txt); 50-52 are 20-31 deg off.
std::vector<int> CabinetLoops(const Vocabulary& vocabulary, const std::vector<cv::Mat>& cabinet, const char* tag);

}  // namespace recon::test

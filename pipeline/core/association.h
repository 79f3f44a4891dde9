// Timestamp association of two streams (estimate ↔ ground truth, colour ↔ depth).
#pragma once

#include <cstddef>
#include <utility>
#include <vector>

namespace recon {

// One-to-one association of timestamps `a` with timestamps `b` (both sorted ascending, seconds):
// every a[i] proposes its two neighbours in `b` (the last b < a[i] and the first b >= a[i]) when
// |b - a[i]| <= max_dt; proposals are accepted greedily by increasing |dt| (ties by a-index, then
// b-index) unless either side is already taken. This is the TUM benchmark rule as implemented in
// ../shared/tools/trajeval.py (`associate`). Returns (a-index, b-index) pairs sorted by a-index.
std::vector<std::pair<size_t, size_t>> AssociateByTime(const std::vector<double>& a, const std::vector<double>& b,
                                                       double max_dt);

}  // namespace recon

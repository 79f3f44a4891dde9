#include "pipeline/core/association.h"

#include <algorithm>
#include <cmath>
#include <tuple>

namespace recon {

std::vector<std::pair<size_t, size_t>> AssociateByTime(const std::vector<double>& a, const std::vector<double>& b,
                                                       double max_dt) {
  // Candidates (|dt|, i, k), as trajeval.py builds them: np.searchsorted (side 'left') is lower_bound.
  std::vector<std::tuple<double, size_t, size_t>> candidates;
  candidates.reserve(2 * a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    const size_t j = static_cast<size_t>(std::lower_bound(b.begin(), b.end(), a[i]) - b.begin());
    for (size_t k = (j == 0 ? 0 : j - 1); k <= j && k < b.size(); ++k) {
      const double dt = std::abs(b[k] - a[i]);
      if (dt <= max_dt) candidates.emplace_back(dt, i, k);
    }
  }
  // Lexicographic order = Python's tuple sort: by |dt|, then a-index, then b-index.
  std::sort(candidates.begin(), candidates.end());

  std::vector<char> used_a(a.size(), 0), used_b(b.size(), 0);
  std::vector<std::pair<size_t, size_t>> out;
  for (const auto& [dt, i, k] : candidates) {
    if (used_a[i] || used_b[k]) continue;
    used_a[i] = used_b[k] = 1;
    out.emplace_back(i, k);
  }
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace recon

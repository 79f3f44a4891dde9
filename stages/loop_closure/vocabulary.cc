// Vocabulary training and use. Training follows T-RO 2012 sec. III: the descriptors are clustered
// into k groups, each group again into k, `depth` levels deep (Nistér & Stewénius 2006, sec. 3).
// Each clustering is k-means in Hamming space with the bitwise majority of the members as the centre
// (for binary vectors the majority minimises the summed Hamming distance, so it is the k-medians
// update), seeded k-means++ style (Arthur & Vassilvitskii 2007): each further seed is drawn with
// probability proportional to its squared distance to the nearest seed already chosen. The last
// assignment of every clustering is the one Quantise's descent makes, so each leaf keeps at least
// one training descriptor and n_w >= 1 in idf(w) = log(N / n_w).
// The Hamming loops are compiled twice, generic and with POPCNT, and chosen at run time (as in
// stages/registration/matching.cc): the build itself targets baseline x86-64.
#include "stages/loop_closure/vocabulary.h"

#include "pipeline/core/hamming.h"

#include <algorithm>
#include <array>
#include <climits>
#include <cmath>
#include <cstring>
#include <deque>
#include <numeric>
#include <random>
#include <stdexcept>


#include "pipeline/core/random.h"

namespace recon {

void VocabularyOptions::Describe(OptionVisitor& v) {
  v.Field("branching", &branching, Range(2, 64).Doc("k, children per node of the vocabulary tree"));
  v.Field("depth", &depth, Range(1, 16).Doc("levels of the tree; at most branching^depth words (<= 2^24)"));
  v.Field("max_descriptors", &max_descriptors,
          Range(1, 100000000).Doc("training sample cap, descriptors (uniform deterministic subsample)"));
  v.Field("kmeans_iterations", &kmeans_iterations, Range(1, 1000).Doc("k-majority centre updates per node"));
}

void VocabularyOptions::Check() const {
  CheckSpecs(*this);
  if (std::pow(static_cast<double>(branching), depth) > 16777216.0)
    throw OptionError("depth", "branching^depth must be at most 2^24 words");
}

namespace {

constexpr int kBytes = 32;  // 256-bit rBRIEF
using Centre = std::array<uint8_t, kBytes>;


void CheckDescriptors(const cv::Mat& d, const char* who) {
  if (!d.empty() && (d.type() != CV_8UC1 || d.cols != kBytes || d.dims != 2))
    throw std::invalid_argument(std::string(who) + ": descriptors must be N x 32 CV_8UC1");
}

// The words of `count` descriptors (row stride `step`): the descent of T-RO 2012 sec. III.
__attribute__((always_inline)) inline void QuantiseImpl(const VocabularyTree& t, const uint8_t* rows, size_t step,
                                                        size_t count, uint32_t* out) {
  for (size_t i = 0; i < count; ++i) {
    const uint8_t* d = rows + i * step;
    uint32_t node = 0;
    while (t.num_children[node] != 0) {
      const uint32_t first = t.first_child[node], end = first + t.num_children[node];
      uint32_t best = first;
      int best_d = INT_MAX;
      for (uint32_t c = first; c < end; ++c) {
        const int dist = Hamming256(d, &t.centres[static_cast<size_t>(c) * kBytes]);
        if (dist < best_d) best_d = dist, best = c;
      }
      node = best;
    }
    out[i] = t.word[node];
  }
}
void QuantiseGeneric(const VocabularyTree& t, const uint8_t* r, size_t s, size_t n, uint32_t* o) {
  QuantiseImpl(t, r, s, n, o);
}
__attribute__((target("popcnt"))) void QuantisePopcnt(const VocabularyTree& t, const uint8_t* r, size_t s, size_t n,
                                                      uint32_t* o) {
  QuantiseImpl(t, r, s, n, o);
}
void QuantiseRows(const VocabularyTree& t, const uint8_t* rows, size_t step, size_t count, uint32_t* out) {
  if (CpuHasPopcnt()) {
    QuantisePopcnt(t, rows, step, count, out);
  } else {
    QuantiseGeneric(t, rows, step, count, out);
  }
}


// Bytes b of entry v are bit b of v: adding these spreads a descriptor byte over 8 byte-wide counters.
constexpr std::array<uint64_t, 256> kSpreadBits = [] {
  std::array<uint64_t, 256> t{};
  for (int v = 0; v < 256; ++v)
    for (int b = 0; b < 8; ++b)
      if ((v >> b) & 1) t[v] |= uint64_t{1} << (8 * b);
  return t;
}();

// One node's clustering: centres of the non-empty clusters, their members, and the largest member
// distance to the centre (0: all members equal, nothing left to split).
struct Split {
  std::vector<Centre> centres;
  std::vector<std::vector<uint32_t>> members;
  std::vector<int> radius;
};

struct Node {
  const uint8_t* data;                   // the training sample, 32 bytes per descriptor
  const std::vector<uint32_t>* members;  // indices into it
  const uint8_t* Row(size_t i) const { return data + static_cast<size_t>((*members)[i]) * kBytes; }
  size_t size() const { return members->size(); }
};

// k-means++ seeding with the squared Hamming distance; fewer than k seeds when fewer distinct descriptors.
__attribute__((always_inline)) inline std::vector<Centre> SeedImpl(const Node& node, int k, std::mt19937_64& gen) {
  const size_t n = node.size();
  std::vector<Centre> centres;
  std::vector<uint64_t> nearest(n, UINT64_MAX);
  size_t pick = UniformIndex(gen, n);
  for (;;) {
    Centre c;
    std::memcpy(c.data(), node.Row(pick), kBytes);
    centres.push_back(c);
    uint64_t total = 0;
    for (size_t i = 0; i < n; ++i) {
      const uint64_t d = static_cast<uint64_t>(Hamming256(node.Row(i), c.data()));
      nearest[i] = std::min(nearest[i], d * d);
      total += nearest[i];
    }
    if (static_cast<int>(centres.size()) == k || total == 0) return centres;
    uint64_t r = UniformIndex(gen, total);
    for (pick = 0; r >= nearest[pick]; ++pick) r -= nearest[pick];
  }
}

// Each member to its nearest centre (ties to the lower index); true when a label changed.
__attribute__((always_inline)) inline bool AssignImpl(const Node& node, const std::vector<Centre>& centres,
                                                      std::vector<uint8_t>* label, std::vector<int>* dist) {
  bool changed = false;
  for (size_t i = 0; i < node.size(); ++i) {
    const uint8_t* row = node.Row(i);
    int best_d = INT_MAX;
    uint8_t best = 0;
    for (size_t c = 0; c < centres.size(); ++c) {
      const int d = Hamming256(row, centres[c].data());
      if (d < best_d) best_d = d, best = static_cast<uint8_t>(c);
    }
    changed |= (*label)[i] != best;
    (*label)[i] = best;
    (*dist)[i] = best_d;
  }
  return changed;
}

// Centre := bitwise majority of its members (a bit is set when more than half of them have it); an
// empty cluster keeps its centre. Counters are 8 bits wide inside a 64-bit word, flushed every 255 adds.
void UpdateCentres(const Node& node, const std::vector<uint8_t>& label, std::vector<Centre>* centres) {
  const size_t k = centres->size();
  std::vector<uint64_t> lanes(k * kBytes, 0);
  std::vector<uint32_t> counts(k * kBytes * 8, 0), size(k, 0), pending(k, 0);
  auto flush = [&](size_t c) {
    for (int j = 0; j < kBytes; ++j) {
      uint64_t& l = lanes[c * kBytes + j];
      for (int b = 0; b < 8; ++b) counts[(c * kBytes + j) * 8 + b] += static_cast<uint32_t>((l >> (8 * b)) & 0xff);
      l = 0;
    }
    pending[c] = 0;
  };
  for (size_t i = 0; i < node.size(); ++i) {
    const size_t c = label[i];
    const uint8_t* row = node.Row(i);
    for (int j = 0; j < kBytes; ++j) lanes[c * kBytes + j] += kSpreadBits[row[j]];
    ++size[c];
    if (++pending[c] == 255) flush(c);
  }
  for (size_t c = 0; c < k; ++c) {
    flush(c);
    if (size[c] == 0) continue;
    for (int j = 0; j < kBytes; ++j) {
      uint8_t byte = 0;
      for (int b = 0; b < 8; ++b)
        if (2 * counts[(c * kBytes + j) * 8 + b] > size[c]) byte = static_cast<uint8_t>(byte | (1u << b));
      (*centres)[c][j] = byte;
    }
  }
}

__attribute__((always_inline)) inline Split KMajorityImpl(const Node& node, int k, int iterations,
                                                          std::mt19937_64& gen) {
  std::vector<Centre> centres = SeedImpl(node, k, gen);
  std::vector<uint8_t> label(node.size(), 0);
  std::vector<int> dist(node.size(), 0);
  AssignImpl(node, centres, &label, &dist);
  for (int it = 0; it < iterations; ++it) {
    UpdateCentres(node, label, &centres);
    if (!AssignImpl(node, centres, &label, &dist)) break;  // stable: the centres would not move again
  }
  // The assignment above is to the current centres, exactly as Quantise will route. Children in
  // centre order; empty clusters are dropped.
  std::vector<size_t> count(centres.size(), 0);
  for (uint8_t l : label) ++count[l];
  std::vector<int> slot(centres.size(), -1);
  Split s;
  for (size_t c = 0; c < centres.size(); ++c) {
    if (count[c] == 0) continue;
    slot[c] = static_cast<int>(s.centres.size());
    s.centres.push_back(centres[c]);
    s.members.emplace_back().reserve(count[c]);
    s.radius.push_back(0);
  }
  for (size_t i = 0; i < node.size(); ++i) {
    const int t = slot[label[i]];
    s.members[t].push_back((*node.members)[i]);
    s.radius[t] = std::max(s.radius[t], dist[i]);
  }
  return s;
}
Split KMajorityGeneric(const Node& n, int k, int it, std::mt19937_64& g) { return KMajorityImpl(n, k, it, g); }
__attribute__((target("popcnt"))) Split KMajorityPopcnt(const Node& n, int k, int it, std::mt19937_64& g) {
  return KMajorityImpl(n, k, it, g);
}

// All descriptors, or `cap` of them evenly spread over the concatenation (a Bresenham stride: the
// i-th taken is descriptor floor(i T / cap) up to rounding), without randomness.
std::vector<uint8_t> Subsample(const std::vector<cv::Mat>& images, size_t total, size_t cap) {
  const size_t take = std::min(total, cap);
  std::vector<uint8_t> out;
  out.reserve(take * kBytes);
  size_t acc = total - take;  // so that the first descriptor is taken
  for (const cv::Mat& m : images)
    for (int r = 0; r < m.rows; ++r) {
      acc += take;
      if (acc < total) continue;
      acc -= total;
      out.insert(out.end(), m.ptr<uint8_t>(r), m.ptr<uint8_t>(r) + kBytes);
    }
  return out;
}

// Little-endian unsigned integers of `n` bytes, appended, or read at `*pos` (advanced; the length is
// checked beforehand).
}  // namespace

Vocabulary Vocabulary::Train(const std::vector<cv::Mat>& descriptors_per_image, const VocabularyOptions& options,
                             uint64_t seed) {
  options.Check();
  size_t total = 0;
  for (const cv::Mat& m : descriptors_per_image) {
    CheckDescriptors(m, "Vocabulary::Train");
    total += static_cast<size_t>(m.rows);
  }
  if (total == 0) throw std::invalid_argument("Vocabulary::Train: no training descriptors");
  const std::vector<uint8_t> sample =
      Subsample(descriptors_per_image, total, static_cast<size_t>(options.max_descriptors));

  Vocabulary v;
  v.branching_ = options.branching;
  v.depth_ = options.depth;
  VocabularyTree& t = v.tree_;
  auto add_node = [&t](const uint8_t* centre) {
    t.centres.insert(t.centres.end(), centre, centre + kBytes);
    t.first_child.push_back(0);
    t.num_children.push_back(0);
    t.word.push_back(VocabularyTree::kNoWord);
  };
  const Centre zero{};
  add_node(zero.data());
  // Breadth first, so that the children of every node are contiguous.
  struct Pending {
    uint32_t node;
    int level;
    std::vector<uint32_t> members;
  };
  std::deque<Pending> queue;
  std::vector<uint32_t> all(sample.size() / kBytes);
  std::iota(all.begin(), all.end(), 0u);
  queue.push_back({0, 0, std::move(all)});
  std::mt19937_64 gen(seed);
  const bool popcnt = CpuHasPopcnt();
  while (!queue.empty()) {
    Pending p = std::move(queue.front());
    queue.pop_front();
    const Node node{sample.data(), &p.members};
    Split s = popcnt ? KMajorityPopcnt(node, options.branching, options.kmeans_iterations, gen)
                     : KMajorityGeneric(node, options.branching, options.kmeans_iterations, gen);
    t.first_child[p.node] = static_cast<uint32_t>(t.nodes());
    t.num_children[p.node] = static_cast<uint32_t>(s.centres.size());
    for (size_t c = 0; c < s.centres.size(); ++c) {
      const uint32_t child = static_cast<uint32_t>(t.nodes());
      add_node(s.centres[c].data());
      if (p.level + 1 < options.depth && s.radius[c] > 0)
        queue.push_back({child, p.level + 1, std::move(s.members[c])});
    }
  }
  for (uint32_t n = 1; n < t.nodes(); ++n)
    if (t.num_children[n] == 0) {
      t.word[n] = static_cast<uint32_t>(v.node_of_word_.size());
      v.node_of_word_.push_back(n);
    }

  // IDF over the training images (T-RO 2012 eq. 1), counting every descriptor, not only the sample.
  std::vector<uint32_t> images_with(v.node_of_word_.size(), 0), words;
  for (const cv::Mat& m : descriptors_per_image) {
    if (m.rows == 0) continue;
    ++v.training_images_;
    words.resize(static_cast<size_t>(m.rows));
    QuantiseRows(t, m.data, m.step[0], words.size(), words.data());
    std::sort(words.begin(), words.end());
    words.erase(std::unique(words.begin(), words.end()), words.end());
    for (uint32_t w : words) ++images_with[w];
  }
  v.idf_.resize(images_with.size());
  for (size_t w = 0; w < images_with.size(); ++w)
    v.idf_[w] = std::log(static_cast<double>(v.training_images_) / std::max<uint32_t>(images_with[w], 1));
  return v;
}

const uint8_t* Vocabulary::WordCentre(WordId w) const {
  return &tree_.centres[static_cast<size_t>(node_of_word_.at(w)) * kBytes];
}

WordId Vocabulary::Quantise(const uint8_t* descriptor) const {
  if (idf_.empty()) throw std::logic_error("Vocabulary::Quantise: empty vocabulary");
  WordId w = 0;
  QuantiseRows(tree_, descriptor, kBytes, 1, &w);
  return w;
}

BowVector Vocabulary::Transform(const cv::Mat& descriptors) const {
  CheckDescriptors(descriptors, "Vocabulary::Transform");
  BowVector out;
  const size_t n = descriptors.empty() ? 0 : static_cast<size_t>(descriptors.rows);
  if (n == 0 || idf_.empty()) return out;
  std::vector<uint32_t> words(n);
  QuantiseRows(tree_, descriptors.data, descriptors.step[0], n, words.data());
  std::sort(words.begin(), words.end());
  std::vector<std::pair<WordId, double>> weights;
  double sum = 0;
  for (size_t i = 0; i < n;) {
    size_t j = i;
    while (j < n && words[j] == words[i]) ++j;
    const double w = static_cast<double>(j - i) / static_cast<double>(n) * idf_[words[i]];  // tf x idf
    if (w > 0) weights.emplace_back(words[i], w), sum += w;
    i = j;
  }
  out.entries.reserve(weights.size());
  for (const auto& [word, w] : weights) out.entries.emplace_back(word, static_cast<float>(w / sum));
  return out;
}

}  // namespace recon

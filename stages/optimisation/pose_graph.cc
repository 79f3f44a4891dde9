#include "stages/optimisation/pose_graph.h"

#include <fmt/format.h>

#include <cmath>
#include <string_view>
#include <unordered_set>

#include "pipeline/core/error.h"
#include "pipeline/core/text.h"

namespace recon {
namespace {

constexpr const char* kVertexTag = "VERTEX_SE3:QUAT";
constexpr const char* kEdgeTag = "EDGE_SE3:QUAT";
constexpr const char* kAnnotation = "#recon";
constexpr double kQuaternionNormTolerance = 1e-3;

// D = diag(1, 1, 1, s, s, s) applied on both sides: g2o's information is D * ours * D with s = 2 (see
// WriteG2o), ours is D * g2o's * D with s = 1/2. Powers of two, so exact.
Information6 ScaleRotationPart(const Information6& info, double s) {
  Eigen::Matrix<double, 6, 1> d;
  d << 1, 1, 1, s, s, s;
  return d.asDiagonal() * info * d.asDiagonal();
}

// x y z qx qy qz qw, with the quaternion's scalar part made non-negative.
std::string FormatPose(const Eigen::Isometry3d& T) {
  Eigen::Quaterniond q(T.linear());
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Eigen::Vector3d p = T.translation();
  return fmt::format("{:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g} {:.17g}", p.x(), p.y(), p.z(), q.x(), q.y(),
                     q.z(), q.w());
}

bool IsRotation(const Eigen::Matrix3d& R) {
  return R.allFinite() && (R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-6 && R.determinant() > 0;
}

std::vector<std::string_view> SplitFields(std::string_view line) {
  std::vector<std::string_view> fields;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
    if (j > i) fields.push_back(line.substr(i, j - i));
    i = j;
  }
  return fields;
}

// Reads lines of g2o text one at a time, remembering where it is for error messages.
class G2oReader {
 public:
  explicit G2oReader(const std::string& source) : source_(source) {}

  PoseGraph Read(std::string_view text) {
    size_t pos = 0;
    while (pos < text.size()) {
      size_t end = text.find('\n', pos);
      if (end == std::string_view::npos) end = text.size();
      std::string_view line = text.substr(pos, end - pos);
      pos = end + 1;
      ++line_;
      if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
      ReadLine(SplitFields(line));
    }
    if (!pending_key_.empty())
      throw InputError(fmt::format("{}:{}: '#recon {}' is not followed by the element it annotates", source_,
                                   pending_line_, pending_key_));
    Finish();
    return std::move(graph_);
  }

 private:
  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(fmt::format("{}:{}: {}", source_, line_, what));
  }

  int Id(std::string_view field) const {
    long long v = 0;
    if (!ParseInt(field, &v) || v < 0 || v > 2147483647) Fail(fmt::format("'{}' is not a vertex id", field));
    return static_cast<int>(v);
  }

  // Seven numbers x y z qx qy qz qw starting at fields[first].
  Eigen::Isometry3d Pose(const std::vector<std::string_view>& fields, size_t first) const {
    double v[7];
    for (int k = 0; k < 7; ++k) v[k] = ParseDoubleField(fields[first + k], source_, line_);
    const Eigen::Quaterniond q(v[6], v[3], v[4], v[5]);
    if (!(std::abs(q.norm() - 1) <= kQuaternionNormTolerance))
      Fail(fmt::format("quaternion norm {:.9g} is not within {} of 1", q.norm(), kQuaternionNormTolerance));
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.normalized().toRotationMatrix();
    T.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    return T;
  }

  // Takes the pending annotation if it has key `key`; fails when one with another key is pending.
  std::string TakeAnnotation(const char* key, const char* element) {
    if (pending_key_.empty()) return {};
    if (pending_key_ != key)
      Fail(fmt::format("'#recon {}' (line {}) cannot annotate a {} line", pending_key_, pending_line_, element));
    pending_key_.clear();
    return std::move(pending_value_);
  }

  void ReadLine(const std::vector<std::string_view>& f) {
    if (f.empty()) return;
    if (f[0] == kAnnotation) return ReadAnnotation(f);
    if (f[0].front() == '#') return;  // a comment, as in g2o
    if (f[0] == kVertexTag) return ReadVertex(f);
    if (f[0] == kEdgeTag) return ReadEdge(f);
    if (f[0] == "FIX") return ReadFix(f);
    Fail(fmt::format("unknown element '{}': expected {}, {} or FIX", f[0], kVertexTag, kEdgeTag));
  }

  void ReadAnnotation(const std::vector<std::string_view>& f) {
    if (f.size() != 3 || (f[1] != "t" && f[1] != "type")) Fail("expected '#recon t <seconds>' or '#recon type <type>'");
    if (!pending_key_.empty()) Fail(fmt::format("two annotations in a row (the first on line {})", pending_line_));
    pending_key_ = std::string(f[1]);
    pending_value_ = std::string(f[2]);
    pending_line_ = line_;
  }

  void ReadVertex(const std::vector<std::string_view>& f) {
    if (f.size() != 9)
      Fail(fmt::format("{} needs 8 values 'id x y z qx qy qz qw', found {}", kVertexTag, f.size() - 1));
    PoseGraphNode node;
    node.id = Id(f[1]);
    node.world_from_cam = Pose(f, 2);
    const std::string t = TakeAnnotation("t", kVertexTag);
    if (!t.empty()) node.t = ParseDoubleField(t, source_, line_);
    if (!node_line_.emplace(node.id, line_).second)
      Fail(fmt::format("vertex {} defined twice (first on line {})", node.id, node_line_.at(node.id)));
    graph_.nodes.push_back(node);
  }

  void ReadEdge(const std::vector<std::string_view>& f) {
    if (f.size() != 31)
      Fail(fmt::format("{} needs 30 values 'i j x y z qx qy qz qw' + 21 information entries, found {}", kEdgeTag,
                       f.size() - 1));
    PoseGraphEdge edge;
    edge.i = Id(f[1]);
    edge.j = Id(f[2]);
    if (edge.i == edge.j) Fail(fmt::format("edge from vertex {} to itself", edge.i));
    edge.T_i_j = Pose(f, 3);
    Information6 g2o_info;
    size_t k = 10;
    for (int r = 0; r < 6; ++r)
      for (int c = r; c < 6; ++c) g2o_info(r, c) = g2o_info(c, r) = ParseDoubleField(f[k++], source_, line_);
    for (int r = 0; r < 6; ++r)
      if (g2o_info(r, r) < 0) Fail(fmt::format("information diagonal entry {} is negative", r + 1));
    edge.information = ScaleRotationPart(g2o_info, 0.5);
    std::string type = TakeAnnotation("type", kEdgeTag);
    if (type.empty()) type = edge.j == edge.i + 1 ? "odometry" : "loop";
    if (!IsKnownEdgeType(type))
      Fail(fmt::format("unknown edge type '{}': expected odometry, loop, broken, imu or gravity", type));
    edge.type = type;
    graph_.edges.push_back(edge);
    edge_lines_.push_back(line_);
  }

  void ReadFix(const std::vector<std::string_view>& f) {
    if (f.size() < 2) Fail("FIX needs at least one vertex id");
    for (size_t k = 1; k < f.size(); ++k) fixes_.push_back({Id(f[k]), line_});
  }

  // Checks references once every vertex is known (g2o allows FIX before the vertex).
  void Finish() {
    const auto index = graph_.IndexById();
    for (size_t e = 0; e < graph_.edges.size(); ++e)
      for (int id : {graph_.edges[e].i, graph_.edges[e].j})
        if (!index.count(id))
          throw InputError(
              fmt::format("{}:{}: edge names vertex {}, which is not defined", source_, edge_lines_[e], id));
    for (const auto& [id, line] : fixes_) {
      const auto it = index.find(id);
      if (it == index.end())
        throw InputError(fmt::format("{}:{}: FIX names vertex {}, which is not defined", source_, line, id));
      graph_.nodes[it->second].fixed = true;
    }
  }

  const std::string& source_;
  int line_ = 0;
  PoseGraph graph_;
  std::unordered_map<int, int> node_line_;   // vertex id -> line of its definition
  std::vector<int> edge_lines_;              // line of each edge
  std::vector<std::pair<int, int>> fixes_;   // (vertex id, line)
  std::string pending_key_, pending_value_;  // an annotation waiting for its element
  int pending_line_ = 0;
};

template <class T>
T Get(const nlohmann::json& j, const char* key) {
  return j.at(key).get<T>();
}

}  // namespace

std::unordered_map<int, size_t> PoseGraph::IndexById() const {
  std::unordered_map<int, size_t> index;
  index.reserve(nodes.size());
  for (size_t k = 0; k < nodes.size(); ++k) index[nodes[k].id] = k;
  return index;
}

bool IsKnownEdgeType(const std::string& type) {
  return type == "odometry" || type == "loop" || type == "broken" || type == "imu" || type == "gravity";
}

std::string ValidatePoseGraph(const PoseGraph& graph) {
  std::unordered_set<int> ids;
  for (const PoseGraphNode& n : graph.nodes) {
    if (!ids.insert(n.id).second) return fmt::format("node id {} appears twice", n.id);
    if (!n.world_from_cam.translation().allFinite() || !IsRotation(n.world_from_cam.linear()))
      return fmt::format("node {} has a non-finite or non-rigid pose", n.id);
  }
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    const PoseGraphEdge& edge = graph.edges[e];
    if (!ids.count(edge.i) || !ids.count(edge.j))
      return fmt::format("edge {} ({} -> {}) names an unknown node", e, edge.i, edge.j);
    if (edge.i == edge.j) return fmt::format("edge {} connects node {} to itself", e, edge.i);
    if (!IsKnownEdgeType(edge.type)) return fmt::format("edge {} has unknown type '{}'", e, edge.type);
    if (!edge.T_i_j.translation().allFinite() || !IsRotation(edge.T_i_j.linear()))
      return fmt::format("edge {} ({} -> {}) has a non-finite or non-rigid T_i_j", e, edge.i, edge.j);
    if (!edge.information.allFinite())
      return fmt::format("edge {} ({} -> {}) has non-finite information", e, edge.i, edge.j);
  }
  return {};
}

std::string WriteG2o(const PoseGraph& graph) {
  std::string out =
      "# recon pose graph, g2o SE3:QUAT. Information is g2o's: over [t, vec(q)] of T_i_j^-1 T_i^-1 T_j.\n"
      "# '#recon t <s>' / '#recon type <type>' annotate the line that follows.\n";
  for (const PoseGraphNode& n : graph.nodes) {
    out += fmt::format("{} t {:.17g}\n", kAnnotation, n.t);
    out += fmt::format("{} {} {}\n", kVertexTag, n.id, FormatPose(n.world_from_cam));
  }
  for (const PoseGraphNode& n : graph.nodes)
    if (n.fixed) out += fmt::format("FIX {}\n", n.id);
  for (const PoseGraphEdge& e : graph.edges) {
    const Information6 info = ScaleRotationPart(e.information, 2.0);
    out += fmt::format("{} type {}\n", kAnnotation, e.type);
    out += fmt::format("{} {} {} {}", kEdgeTag, e.i, e.j, FormatPose(e.T_i_j));
    for (int r = 0; r < 6; ++r)
      for (int c = r; c < 6; ++c) out += fmt::format(" {:.17g}", info(r, c));
    out += '\n';
  }
  return out;
}

PoseGraph ReadG2o(const std::string& text, const std::string& source) { return G2oReader(source).Read(text); }

nlohmann::json PoseGraphToJson(const PoseGraph& graph) {
  nlohmann::json nodes = nlohmann::json::array();
  for (const PoseGraphNode& n : graph.nodes)
    nodes.push_back(
        {{"id", n.id}, {"t", n.t}, {"fixed", n.fixed}, {"world_from_cam", IsometryToJson(n.world_from_cam)}});
  nlohmann::json edges = nlohmann::json::array();
  for (const PoseGraphEdge& e : graph.edges) {
    nlohmann::json info = nlohmann::json::array();
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c < 6; ++c) info.push_back(e.information(r, c));
    edges.push_back(
        {{"i", e.i}, {"j", e.j}, {"type", e.type}, {"T_i_j", IsometryToJson(e.T_i_j)}, {"information", info}});
  }
  return {{"version", 1}, {"nodes", nodes}, {"edges", edges}};
}

PoseGraph PoseGraphFromJson(const nlohmann::json& j, const std::string& source) {
  try {
    if (Get<int>(j, "version") != 1) throw InputError(fmt::format("{}: unsupported pose graph version", source));
    PoseGraph graph;
    for (const auto& n : j.at("nodes")) {
      PoseGraphNode node;
      node.id = Get<int>(n, "id");
      node.t = Get<double>(n, "t");
      node.fixed = Get<bool>(n, "fixed");
      node.world_from_cam = IsometryFromJson(n.at("world_from_cam"));
      graph.nodes.push_back(node);
    }
    for (const auto& e : j.at("edges")) {
      PoseGraphEdge edge;
      edge.i = Get<int>(e, "i");
      edge.j = Get<int>(e, "j");
      edge.type = Get<std::string>(e, "type");
      edge.T_i_j = IsometryFromJson(e.at("T_i_j"));
      const auto& info = e.at("information");
      if (!info.is_array() || info.size() != 36) throw std::runtime_error("information must have 36 numbers");
      for (int r = 0; r < 6; ++r)
        for (int c = 0; c < 6; ++c) edge.information(r, c) = info[static_cast<size_t>(r * 6 + c)].get<double>();
      graph.edges.push_back(edge);
    }
    const std::string problem = ValidatePoseGraph(graph);
    if (!problem.empty()) throw InputError(fmt::format("{}: {}", source, problem));
    return graph;
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& ex) {
    throw InputError(fmt::format("{}: malformed pose graph: {}", source, ex.what()));
  }
}

}  // namespace recon

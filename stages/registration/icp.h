// Local refinement of a relative pose between two keyframe clouds: point-to-plane ICP
// (Chen & Medioni 1992; Gauss-Newton on SE(3)) or coloured ICP (Park, Zhou & Koltun, ICCV 2017:
// E = (1 - delta) E_C + delta E_G, the photometric term on the intensity gradient in each target
// point's tangent plane), coarse-to-fine over voxel sizes. Correspondences come from a voxel hash of
// the target (nearest neighbour within the level's maximum distance).
#pragma once

#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "pipeline/config/options.h"
#include "pipeline/core/depth_noise.h"
#include "pipeline/core/edge.h"
#include "stages/features/cloud_features.h"

namespace recon {

// Options of ICP (YAML section "icp").
struct IcpOptions {
  DepthNoise depth_noise;  // the session's depth noise model (set by the pipeline from the session; not an option)
  std::string method = "point_to_plane";         // point_to_plane | coloured
  std::vector<double> voxel_levels = {0.04, 0.02};  // m, coarse to fine; a level below the cloud's voxel size uses the cloud as is
  int max_iterations = 20;                       // Gauss-Newton iterations per level
  double max_correspondence_factor = 2.0;        // max correspondence distance = factor x level voxel size
  double lambda_geometric = 0.968;               // delta of Park et al. (weight of the geometric term)
  double convergence = 1e-4;                     // stop a level when the update is below this (rad and m)
  double min_fitness = 0.3;                      // an edge needs this fraction of source points with a correspondence
  double max_rmse = 0.02;                        // m, and an inlier RMSE at most this (at the finest level)
  bool depth_weighting = true;                   // weight residuals by the inverse depth-noise variance of both points
  int effective_points = 200;                    // the information counts at most this many correspondences as independent

  void Describe(OptionVisitor& v);
  void Check() const;
};

struct IcpResult {
  bool ok = false;
  std::string reason;                 // why it failed (fitness, RMSE, empty cloud)
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();  // maps source points into the target frame
  double fitness = 0;                 // fraction of source points with a correspondence (finest level)
  double rmse = 0;                    // m, of the point distances over the correspondences (finest level)
  Information6 information = Information6::Zero();  // from the correspondences, edge.h's convention
  int iterations = 0;                 // over all levels
};

// Refines `init` (T_target_source). Never throws for data: empty, NaN or tiny clouds give ok = false
// with a reason.
IcpResult AlignIcp(const CloudFeatures& target, const CloudFeatures& source, const Eigen::Isometry3d& init,
                   const IcpOptions& options);

// How well T aligns the clouds: the fraction of source points with a target point within
// `max_distance` after transforming by T, and the RMSE of those distances.
struct AlignmentQuality {
  double fitness = 0;
  double rmse = 0;
  size_t correspondences = 0;
};
AlignmentQuality EvaluateAlignment(const CloudFeatures& target, const CloudFeatures& source,
                                   const Eigen::Isometry3d& T_target_source, double max_distance);

}  // namespace recon

// Mesh extraction from the TSDF: marching cubes (Lorensen & Cline 1987) over the whole sparse volume,
// seamless across blocks, with shared vertices so that the mesh is watertight where observed.
#pragma once

#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "pipeline/config/options.h"
#include "stages/export/mesh.h"
#include "stages/export/tsdf.h"

namespace recon {

// Options of the mesh extraction (YAML section `mesh`).
struct MeshOptions {
  double min_weight = 1.0;          // voxels with less accumulated weight are unobserved (1 = one frame at 1 m
                                    // with depth weighting)
  int min_component_triangles = 0;  // connected components with fewer triangles are removed (0 = keep all)

  void Describe(OptionVisitor& v);
  // Range checks; throws OptionError(field, message).
  void Check() const;
};

// Extracts the zero level set of `volume`. A cell (8 neighbouring voxel centres, possibly in up to 8
// blocks) is meshed when all its corners are observed (weight >= min_weight). Each vertex lies on a
// grid edge and is shared by every cell around that edge; its colour is interpolated along the edge,
// its normal is the normalised TSDF gradient (pointing to the observed free side). Triangles are
// counter-clockwise seen from the free side. Parallel over blocks, stitched in sorted block order:
// the same volume gives the same mesh for any thread count.
Mesh ExtractMesh(const TsdfVolume& volume, const MeshOptions& options);

// ExtractMesh in two steps: the surface (every component; depends on min_weight only) and the
// clean-up (RemoveSmallComponents with min_component_triangles). ExtractMesh = FinishMesh of
// ExtractSurface. The export caches the surface, so that changing min_component_triangles does not
// need the volume.
Mesh ExtractSurface(const TsdfVolume& volume, const MeshOptions& options);
void FinishMesh(const MeshOptions& options, Mesh* surface);

// Versioned binary blob of a mesh ("RMSH", checksum) for the cache.
std::string EncodeMesh(const Mesh& mesh);
bool DecodeMesh(std::string_view bytes, Mesh* mesh, std::string* error);

namespace mc {

// The triangles of each of the 256 marching-cubes cases, as triples of cube edges. Cube corner c
// sits at (c & 1, c >> 1 & 1, c >> 2 & 1); edge 4 a + k runs along axis a from the corner whose other
// two coordinates are the bits of k (axis a + 1 first); case bit c is set when corner c is inside
// (tsdf < 0). Built from the cube's faces rather than typed in: on each face the crossing edges
// bounding a run of inside corners are joined (so inside corners that only touch diagonally are
// separated, the same choice on both sides of a face: no cracks), oriented counter-clockwise about
// the outward normal, chained into loops and fanned into triangles.
struct CaseTable {
  std::vector<int> first;                 // 257 entries: triangles of case i are [first[i], first[i + 1])
  std::vector<std::array<int, 3>> edges;  // cube edges of each triangle
};
CaseTable BuildCaseTable();

// Lower corner and axis of cube edge e.
int EdgeCorner(int e);
inline int EdgeAxis(int e) { return e / 4; }

}  // namespace mc

}  // namespace recon

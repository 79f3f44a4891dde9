// Mesh clean-up after extraction: unreferenced vertices and small connected components.
#pragma once

#include "stages/export/mesh.h"

namespace recon {

// Removes the vertices no triangle references (with their normals and colours), keeping the order
// of the others and renumbering the triangles.
void RemoveUnreferencedVertices(Mesh* mesh);

// Removes the connected components (triangles connected through shared vertices) with fewer than
// `min_triangles` triangles, then the vertices left unreferenced. 0 or 1 keeps everything.
void RemoveSmallComponents(Mesh* mesh, int min_triangles);

// Number of connected components (through shared vertices) of the mesh's triangles.
int CountComponents(const Mesh& mesh);

}  // namespace recon

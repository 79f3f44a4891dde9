#!/usr/bin/python3
"""The Open3D peer of scripts/bench: the same session through Open3D's public Python API.

Frame-to-frame RGB-D odometry with the hybrid (photometric + geometric) term, then
ScalableTSDFVolume integration of every frame with the odometry poses and triangle-mesh extraction.
Writes the trajectory (TUM format) and the mesh, and prints one JSON line with the timings:
  {"frames": N, "odometry_s": ..., "integration_s": ..., "mesh_s": ..., "total_s": ..., "failed_pairs": K,
   "vertices": V, "triangles": T}

  /usr/bin/python3 scripts/bench_open3d.py SESSION --fx FX --fy FY --cx CX --cy CY [--depth-scale 5000]
        [--voxel 0.01] [--max-depth 3.0] [--trajectory OUT.txt] [--mesh OUT.ply]

SESSION is a TUM-layout folder (rgb.txt, depth.txt). Needs Debian's python3-open3d.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import open3d as o3d


def read_list(path):
    entries = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            t, name = line.split()[:2]
            entries.append((float(t), name))
    return sorted(entries)


def associate(rgb, depth, max_dt=0.02):
    """Colour and depth paired one-to-one by timestamp, greedily by |dt| (as recon's decode does)."""
    candidates = []
    j0 = 0
    for i, (t, _) in enumerate(rgb):
        while j0 < len(depth) and depth[j0][0] < t - max_dt:
            j0 += 1
        j = j0
        while j < len(depth) and depth[j][0] <= t + max_dt:
            candidates.append((abs(depth[j][0] - t), i, j))
            j += 1
    used_i, used_j, pairs = set(), set(), []
    for _, i, j in sorted(candidates):
        if i in used_i or j in used_j:
            continue
        used_i.add(i)
        used_j.add(j)
        pairs.append((i, j))
    return sorted(pairs)


def quaternion(R):
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    w = np.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2
    x = np.sqrt(max(0.0, 1.0 + R[0, 0] - R[1, 1] - R[2, 2])) / 2
    y = np.sqrt(max(0.0, 1.0 - R[0, 0] + R[1, 1] - R[2, 2])) / 2
    z = np.sqrt(max(0.0, 1.0 - R[0, 0] - R[1, 1] + R[2, 2])) / 2
    x = np.copysign(x, R[2, 1] - R[1, 2])
    y = np.copysign(y, R[0, 2] - R[2, 0])
    z = np.copysign(z, R[1, 0] - R[0, 1])
    q = np.array([x, y, z, w])
    return q / np.linalg.norm(q)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("session")
    for k in ("fx", "fy", "cx", "cy"):
        p.add_argument("--" + k, type=float, required=True)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--depth-scale", type=float, default=5000.0)
    p.add_argument("--voxel", type=float, default=0.01, help="TSDF voxel, m (recon's default)")
    p.add_argument("--max-depth", type=float, default=3.0, help="m (recon's tsdf.max_depth)")
    p.add_argument("--trajectory", default=None)
    p.add_argument("--mesh", default=None)
    a = p.parse_args()

    rgb = read_list(os.path.join(a.session, "rgb.txt"))
    depth = read_list(os.path.join(a.session, "depth.txt"))
    pairs = associate(rgb, depth)
    if len(pairs) < 2:
        sys.exit(f"bench_open3d: {a.session}: fewer than two colour/depth pairs")
    intrinsic = o3d.camera.PinholeCameraIntrinsic(a.width, a.height, a.fx, a.fy, a.cx, a.cy)
    start = time.perf_counter()

    def load(k):
        i, j = pairs[k]
        colour = o3d.io.read_image(os.path.join(a.session, rgb[i][1]))
        d = o3d.io.read_image(os.path.join(a.session, depth[j][1]))
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            colour, d, depth_scale=a.depth_scale, depth_trunc=a.max_depth, convert_rgb_to_intensity=False)

    def intensity(rgbd):
        # Odometry wants a one-channel intensity image; integration keeps the colour.
        return o3d.geometry.RGBDImage.create_from_color_and_depth(
            rgbd.color, rgbd.depth, depth_scale=1.0, depth_trunc=a.max_depth, convert_rgb_to_intensity=True)

    # Odometry, frame to frame; the images are kept for the integration (timed separately).
    t0 = time.perf_counter()
    frames = [load(0)]
    poses = [np.eye(4)]
    failed = 0
    option = o3d.pipelines.odometry.OdometryOption()
    jacobian = o3d.pipelines.odometry.RGBDOdometryJacobianFromHybridTerm()
    previous = intensity(frames[0])
    for k in range(1, len(pairs)):
        frames.append(load(k))
        current = intensity(frames[-1])
        ok, trans, _ = o3d.pipelines.odometry.compute_rgbd_odometry(
            previous, current, intrinsic, np.eye(4), jacobian, option)
        if not ok:
            failed += 1
            trans = np.eye(4)
        # trans maps points of the previous frame into the current one: cam_k <- cam_{k-1}.
        poses.append(poses[-1] @ np.linalg.inv(trans))
        previous = current
    odometry_s = time.perf_counter() - t0

    t0 = time.perf_counter()
    volume = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=a.voxel, sdf_trunc=4 * a.voxel, color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8)
    for rgbd, pose in zip(frames, poses):
        volume.integrate(rgbd, intrinsic, np.linalg.inv(pose))
    integration_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    mesh = volume.extract_triangle_mesh()
    mesh_s = time.perf_counter() - t0
    total_s = time.perf_counter() - start

    if a.trajectory:
        with open(a.trajectory, "w") as f:
            f.write("# timestamp tx ty tz qx qy qz qw (Open3D RGB-D odometry, hybrid term)\n")
            for (i, _), pose in zip(pairs, poses):
                q = quaternion(pose[:3, :3])
                t = pose[:3, 3]
                f.write(f"{rgb[i][0]:.6f} {t[0]:.9f} {t[1]:.9f} {t[2]:.9f} {q[0]:.9f} {q[1]:.9f} {q[2]:.9f} {q[3]:.9f}\n")
    if a.mesh:
        o3d.io.write_triangle_mesh(a.mesh, mesh)
    print(json.dumps({"frames": len(pairs), "odometry_s": odometry_s, "integration_s": integration_s,
                      "mesh_s": mesh_s, "total_s": total_s, "failed_pairs": failed,
                      "vertices": len(mesh.vertices), "triangles": len(mesh.triangles)}))


if __name__ == "__main__":
    main()

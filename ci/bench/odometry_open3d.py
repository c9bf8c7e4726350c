#!/usr/bin/env python3
"""Peer for arlight's `maps` + `tracking` stages: Open3D's tensor RGB-D odometry,
o3d.t.pipelines.odometry.rgbd_odometry_multi_scale, frame to frame over a TUM folder.

- Frames: rgb.txt and depth.txt associated as TUM's associate.py (greedy one-to-one on the
  smallest |dt|, |dt| < 20 ms), in depth-time order.
- Intrinsics: intrinsics.txt in the folder, else the folder-name preset (fr1, fr2, fr3).
- Depth scale 5000, depth_max 3.0 m, convergence criteria [10, 5, 3] iterations (Open3D's
  default; its list runs from the coarsest pyramid level to the finest), identity initial guess,
  Open3D's default loss parameters; --method PointToPlane (depth only) or Hybrid (depth +
  intensity).
- Timing: a host clock around each pair's odometry call (images are loaded beforehand, one
  untimed call warms up); the median over pairs.
- Poses are chained camera-to-world with the first frame as the identity; --trajectory FILE
  writes them in TUM format with the depth timestamps. With groundtruth.txt in the folder, the
  ATE RMSE (rigid alignment, no scale, matched within 20 ms) is reported too.

Prints one JSON object:
{"peer", "input", "method", "median_ms_per_pair", "p10_ms", "p90_ms", "pairs", "trajectory",
 "ate_rmse", "ate_matched"}.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import open3d as o3d
import open3d.core as o3c

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tum  # noqa: E402

DEFAULT_INPUT = os.path.normpath(os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "shared", "data", "tum_fr1_xyz_37"))
METHODS = {"PointToPlane": o3d.t.pipelines.odometry.Method.PointToPlane,
           "Hybrid": o3d.t.pipelines.odometry.Method.Hybrid,
           "Intensity": o3d.t.pipelines.odometry.Method.Intensity}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", nargs="?", default=DEFAULT_INPUT, help="TUM folder (default: %(default)s)")
    ap.add_argument("--method", choices=sorted(METHODS), default="Hybrid", help="default Hybrid")
    ap.add_argument("--frames", type=int, default=0, help="use the first N associated frames (0: all)")
    ap.add_argument("--trajectory", metavar="FILE", default=None, help="write the poses (TUM format)")
    ap.add_argument("--depth-max", type=float, default=3.0, help="m (default 3.0)")
    ap.add_argument("--iterations", default="10,5,3", help="per pyramid level (default 10,5,3)")
    args = ap.parse_args()

    folder = args.input
    frames = tum.frames(folder)
    if args.frames > 0:
        frames = frames[:args.frames]
    if len(frames) < 2:
        raise SystemExit(f"{folder}: fewer than 2 associated frames")
    if any(rgb is None for _, _, rgb in frames):
        raise SystemExit(f"{folder}: no rgb.txt; odometry needs colour")
    fx, fy, cx, cy = tum.intrinsics(folder)
    K = o3c.Tensor([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]], o3c.Dtype.Float64)
    criteria = [o3d.t.pipelines.odometry.OdometryConvergenceCriteria(int(n))
                for n in args.iterations.split(",")]
    method = METHODS[args.method]

    images = []
    for _, dpath, cpath in frames:
        depth = o3d.t.io.read_image(dpath)
        colour = o3d.t.io.read_image(cpath)
        if depth.is_empty() or colour.is_empty():
            raise SystemExit(f"cannot read {dpath} or {cpath}")
        images.append(o3d.t.geometry.RGBDImage(colour, depth))

    def odometry(source, target):
        # Returns T such that x_target = T x_source: source = the new frame, target = the last
        # one, so T is the new camera's pose in the last camera's frame.
        return o3d.t.pipelines.odometry.rgbd_odometry_multi_scale(
            source, target, K, o3c.Tensor(np.eye(4)), tum.DEPTH_SCALE, args.depth_max,
            criteria, method)

    odometry(images[1], images[0])  # warm-up, untimed
    poses = [np.eye(4)]
    samples = []
    for k in range(1, len(images)):
        t0 = time.perf_counter_ns()
        res = odometry(images[k], images[k - 1])
        samples.append(time.perf_counter_ns() - t0)
        poses.append(poses[-1] @ res.transformation.numpy())

    stamps = [t for t, _, _ in frames]
    if args.trajectory:
        tum.write_trajectory(args.trajectory, stamps, poses)
    ate, matched = None, 0
    gt = os.path.join(folder, "groundtruth.txt")
    if os.path.exists(gt):
        ate, matched = tum.ate_rmse(stamps, [T[:3, 3] for T in poses], gt)

    med, p10, p90 = tum.percentiles_ms(samples)
    print(json.dumps({
        "peer": f"open3d {o3d.__version__} {args.method}",
        "input": os.path.abspath(folder),
        "method": args.method,
        "median_ms_per_pair": round(med, 3), "p10_ms": round(p10, 3), "p90_ms": round(p90, 3),
        "pairs": len(samples),
        "trajectory": os.path.abspath(args.trajectory) if args.trajectory else None,
        "ate_rmse": None if ate is None else round(ate, 5),
        "ate_matched": matched,
    }))


if __name__ == "__main__":
    main()

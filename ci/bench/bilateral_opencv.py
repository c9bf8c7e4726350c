#!/usr/bin/env python3
"""Peer for arlight's `bilateral` stage: OpenCV's cv2.bilateralFilter on the depth frames of a
TUM folder, as float32 metres (16-bit PNG / 5000), d=7, sigmaColor=0.03 m, sigmaSpace=4.5 px.

Times every call with a host clock (the peer runs on the CPU, so there is no GPU timestamp to
take), after a warm-up, REPEATS times per frame, and prints one JSON object:
{"peer", "input", "frames", "median_ms", "p10_ms", "p90_ms", "samples", "threads"}.

The frames are the folder's associated depth frames (TUM associate.py pairing with rgb.txt),
the same ones `arlight bench --input tum:DIR` processes; --frames N keeps the first N.
"""
import argparse
import json
import os
import sys
import time

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import tum  # noqa: E402

DEFAULT_INPUT = os.path.normpath(os.path.join(
    os.path.dirname(os.path.abspath(__file__)), "..", "..", "..", "shared", "data", "tum_fr1_xyz_37"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("input", nargs="?", default=DEFAULT_INPUT, help="TUM folder (default: %(default)s)")
    ap.add_argument("--frames", type=int, default=0, help="use the first N associated frames (0: all)")
    ap.add_argument("--all-depth", action="store_true",
                    help="use every frame of depth.txt, paired or not")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per frame (default 5)")
    ap.add_argument("--warmup", type=int, default=10, help="untimed calls before timing (default 10)")
    ap.add_argument("--threads", type=int, default=None, help="cv2.setNumThreads(N)")
    args = ap.parse_args()

    if args.threads is not None:
        cv2.setNumThreads(args.threads)
    folder = args.input
    if args.all_depth:
        paths = [os.path.join(folder, f[0]) for _, f in tum.read_list(os.path.join(folder, "depth.txt"))]
    else:
        paths = [d for _, d, _ in tum.frames(folder)]
    if args.frames > 0:
        paths = paths[:args.frames]
    if not paths:
        raise SystemExit(f"{folder}: no depth frames")

    depths = []
    for p in paths:
        raw = cv2.imread(p, cv2.IMREAD_UNCHANGED)
        if raw is None or raw.dtype != np.uint16 or raw.ndim != 2:
            raise SystemExit(f"{p}: expected a 16-bit single-channel PNG")
        depths.append(np.ascontiguousarray(raw.astype(np.float32) / np.float32(tum.DEPTH_SCALE)))

    def run(depth):
        return cv2.bilateralFilter(depth, d=7, sigmaColor=0.03, sigmaSpace=4.5)

    for i in range(args.warmup):
        run(depths[i % len(depths)])
    samples = []
    for depth in depths:
        for _ in range(args.repeats):
            t0 = time.perf_counter_ns()
            run(depth)
            samples.append(time.perf_counter_ns() - t0)

    med, p10, p90 = tum.percentiles_ms(samples)
    print(json.dumps({
        "peer": f"opencv {cv2.__version__}",
        "input": os.path.abspath(folder),
        "frames": len(depths),
        "width": int(depths[0].shape[1]), "height": int(depths[0].shape[0]),
        "median_ms": round(med, 4), "p10_ms": round(p10, 4), "p90_ms": round(p90, 4),
        "samples": len(samples),
        "threads": cv2.getNumThreads(),
    }))


if __name__ == "__main__":
    main()

"""TUM RGB-D helpers shared by the peer benchmarks: file lists, association, intrinsics
presets, trajectories and ATE. numpy only, so that every peer script uses the same code.

Run as a script, `python tum.py pairs DIR` prints the number of associated pairs of a folder.
"""
import os
import sys

import numpy as np

DEPTH_SCALE = 5000.0  # TUM depth PNG units per metre
MAX_DT = 0.02  # s, TUM associate.py's default max_difference

# Intrinsics presets by folder name (DESIGN.md, "Intrinsics"): fx fy cx cy in depth pixels.
PRESETS = (
    (("freiburg1", "fr1"), (517.3, 516.5, 318.6, 255.3)),
    (("freiburg2", "fr2"), (520.9, 521.0, 325.1, 249.7)),
    (("freiburg3", "fr3"), (535.4, 539.2, 320.1, 247.6)),
)


def read_list(path):
    """A TUM list file (rgb.txt, depth.txt, groundtruth.txt) as [(timestamp, [fields...])]."""
    out = []
    with open(path) as f:
        for line in f:
            line = line.replace(",", " ").strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            out.append((float(parts[0]), parts[1:]))
    return out


def associate(a_stamps, b_stamps, max_dt=MAX_DT):
    """TUM associate.py: every candidate pair with |dt| < max_dt, taken greedily by the smallest
    |dt|, each stamp used at most once. Returns [(i, j)] index pairs sorted by a's index."""
    a = np.asarray(a_stamps, dtype=np.float64)
    b = np.asarray(b_stamps, dtype=np.float64)
    if a.size == 0 or b.size == 0:
        return []
    cand = []
    order = np.argsort(b)
    bs = b[order]
    for i, t in enumerate(a):
        lo = np.searchsorted(bs, t - max_dt, side="left")
        hi = np.searchsorted(bs, t + max_dt, side="right")
        for k in range(lo, hi):
            d = abs(t - bs[k])
            if d < max_dt:
                cand.append((d, i, int(order[k])))
    cand.sort()
    used_a, used_b, pairs = set(), set(), []
    for _, i, j in cand:
        if i in used_a or j in used_b:
            continue
        used_a.add(i)
        used_b.add(j)
        pairs.append((i, j))
    pairs.sort()
    return pairs


def frames(folder):
    """Associated frames of a TUM folder, in depth-time order:
    [(depth_timestamp, depth_path, rgb_path)]. Without rgb.txt, every depth frame (rgb None)."""
    depth = read_list(os.path.join(folder, "depth.txt"))
    rgb_txt = os.path.join(folder, "rgb.txt")
    if not os.path.exists(rgb_txt):
        return [(t, os.path.join(folder, f[0]), None) for t, f in depth]
    rgb = read_list(rgb_txt)
    pairs = associate([t for t, _ in depth], [t for t, _ in rgb])
    return [(depth[i][0], os.path.join(folder, depth[i][1][0]), os.path.join(folder, rgb[j][1][0]))
            for i, j in pairs]


def intrinsics(folder):
    """intrinsics.txt in the folder (fx fy cx cy), else the preset named by the folder."""
    p = os.path.join(folder, "intrinsics.txt")
    if os.path.exists(p):
        with open(p) as f:
            v = [float(x) for x in f.read().replace(",", " ").split()[:4]]
        if len(v) == 4:
            return tuple(v)
    name = os.path.basename(os.path.normpath(folder)).lower()
    for keys, k in PRESETS:
        for key in keys:
            if key in name.replace("-", "_").split("_") or name.startswith(key):
                return k
    raise SystemExit(f"{folder}: no intrinsics.txt and no fr1/fr2/fr3 preset in the folder name")


def quat_to_rot(qx, qy, qz, qw):
    q = np.array([qw, qx, qy, qz], dtype=np.float64)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rot_to_quat(r):
    """Rotation matrix to (qx, qy, qz, qw), qw >= 0."""
    m = np.asarray(r, dtype=np.float64)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        w, x, y, z = 0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def write_trajectory(path, stamps, poses):
    """TUM format: `timestamp tx ty tz qx qy qz qw`, camera-to-world."""
    with open(path, "w") as f:
        for t, T in zip(stamps, poses):
            q = rot_to_quat(T[:3, :3])
            p = T[:3, 3]
            f.write(f"{t:.6f} {p[0]:.6f} {p[1]:.6f} {p[2]:.6f} "
                    f"{q[0]:.6f} {q[1]:.6f} {q[2]:.6f} {q[3]:.6f}\n")


def ate_rmse(stamps, positions, groundtruth_path, max_dt=MAX_DT):
    """TUM evaluate_ate: match estimated to ground-truth stamps (one-to-one, |dt| < 20 ms), align
    the positions rigidly (Horn / Umeyama, rotation and translation, no scale), return
    (rmse, matched)."""
    gt = read_list(groundtruth_path)
    pairs = associate(stamps, [t for t, _ in gt], max_dt)
    if len(pairs) < 3:
        return None, len(pairs)
    est = np.array([positions[i] for i, _ in pairs], dtype=np.float64)
    ref = np.array([[float(v) for v in gt[j][1][:3]] for _, j in pairs], dtype=np.float64)
    me, mr = est.mean(0), ref.mean(0)
    sigma = (ref - mr).T @ (est - me) / len(pairs)
    u, _, vt = np.linalg.svd(sigma)
    s = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        s[2, 2] = -1.0
    r = u @ s @ vt
    t = mr - r @ me
    err = (est @ r.T + t) - ref
    return float(np.sqrt((err * err).sum(1).mean())), len(pairs)


def percentiles_ms(samples_ns):
    a = np.asarray(samples_ns, dtype=np.float64) / 1e6
    return (float(np.median(a)), float(np.percentile(a, 10)), float(np.percentile(a, 90)))


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "pairs":
        print(len(frames(sys.argv[2])))
    else:
        raise SystemExit("usage: tum.py pairs DIR")

#!/usr/bin/env python3
"""JSON plumbing for ci/bench/run (standard library only):

  report.py check FILE                 exit 0 when FILE is `arlight bench --json` output
  report.py has FILE STAGE...          exit 0 when its "stages" has every STAGE
  report.py photometric                read `arlight run --print-config` (TOML) on stdin and
                                       print the tracking section's photometric weight, or
                                       nothing when there is none
  report.py table OUTDIR METHOD SEQ... print the comparison table from OUTDIR/SEQ/*.json and
                                       write OUTDIR/summary.json
"""
import json
import os
import sys

ODOMETRY_STAGES = ("maps", "tracking")


def load_bench(path):
    """The bench JSON object from arlight's stdout, or None. Accepts the whole stdout as one
    JSON object, or else its last line that is one (in case something logged before it)."""
    try:
        with open(path) as f:
            text = f.read()
    except OSError:
        return None
    candidates = [text] + [ln for ln in reversed(text.splitlines()) if ln.lstrip().startswith("{")]
    for c in candidates:
        try:
            obj = json.loads(c)
        except ValueError:
            continue
        if isinstance(obj, dict) and isinstance(obj.get("stages"), dict):
            return obj
    return None


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def fmt_ms(m, lo=None, hi=None):
    if m is None:
        return "-"
    s = f"{m:.2f}"
    if lo is not None and hi is not None:
        s += f" ({lo:.2f}-{hi:.2f})"
    return s


def count(obj, key):
    return "-" if not obj else obj.get(key, "?")


def table(outdir, method, seqs):
    rows, notes, summary = [], [], {"method": method, "sequences": {}}
    device = None
    for seq in seqs:
        d = os.path.join(outdir, seq)
        ar = load_bench(os.path.join(d, "arlight.json"))
        cv = load(os.path.join(d, "opencv.json"))
        o3 = load(os.path.join(d, "open3d.json"))
        if ar and device is None:
            device = ar.get("device", {})
        stages = (ar or {}).get("stages", {})
        seq_sum = {"arlight": ar, "opencv": cv, "open3d": o3}
        summary["sequences"][seq] = seq_sum

        # bilateral vs OpenCV
        b = stages.get("bilateral")
        a_ms = b.get("median_ms") if b else None
        p_ms = cv.get("median_ms") if cv else None
        rows.append((seq, "bilateral",
                     fmt_ms(a_ms, b.get("p10_ms"), b.get("p90_ms")) if b else "-",
                     cv["peer"] if cv else "-",
                     fmt_ms(p_ms, cv.get("p10_ms"), cv.get("p90_ms")) if cv else "-",
                     f"{a_ms / p_ms:.2f}" if a_ms is not None and p_ms else "-",
                     f"{count(b, 'samples')}/{count(cv, 'samples')}"))
        if ar and not b:
            notes.append(f"{seq}: arlight bench has no 'bilateral' stage yet")

        # maps + tracking vs Open3D odometry
        have = ar is not None and all(s in stages for s in ODOMETRY_STAGES)
        if have or o3:
            a_ms = sum(stages[s]["median_ms"] for s in ODOMETRY_STAGES) if have else None
            p_ms = o3.get("median_ms_per_pair") if o3 else None
            ate = ""
            if o3 and o3.get("ate_rmse") is not None:
                ate = f"  (peer ATE {o3['ate_rmse']:.4f} m)"
            rows.append((seq, "maps+tracking", fmt_ms(a_ms),
                         (o3["peer"] + ate) if o3 else "-",
                         fmt_ms(p_ms, o3.get("p10_ms"), o3.get("p90_ms")) if o3 else "-",
                         f"{a_ms / p_ms:.2f}" if a_ms is not None and p_ms else "-",
                         f"{count(stages.get('tracking'), 'samples')}/{count(o3, 'pairs')}"))
            # The whole odometry: maps + tracking + keyframes summed per frame (a frame
            # without a keyframe alignment adds 0), its median over the frames.
            if ar is not None and "odometry_median_ms" in ar:
                k_ms = ar["odometry_median_ms"]
                rows.append((seq, "maps+tracking+keyframes", fmt_ms(k_ms),
                             (o3["peer"] + ate) if o3 else "-",
                             fmt_ms(p_ms, o3.get("p10_ms"), o3.get("p90_ms")) if o3 else "-",
                             f"{k_ms / p_ms:.2f}" if p_ms else "-",
                             f"{count(stages.get('tracking'), 'samples')}/{count(o3, 'pairs')}"))
                seq_sum["odometry_median_ms"] = k_ms
                notes.append(f"{seq}: keyframes aligned on {ar.get('keyframes_samples', 0)} of "
                             f"{count(stages.get('tracking'), 'samples')} timed frames, "
                             f"{ar.get('keyframes_mean_ms', 0.0):.2f} ms per frame on average")
            if have:
                seq_sum["maps_tracking_median_ms"] = a_ms
                if "tracking_iterations_mean" in ar:
                    notes.append(f"{seq}: arlight ran {ar['tracking_iterations_mean']:.1f} "
                                 f"Gauss-Newton iterations per frame, "
                                 f"{ar['tracking_full_iterations_mean']:.1f} at full size")
        elif ar:
            notes.append(f"{seq}: tracking is not built yet (arlight bench has no "
                         f"{' and '.join(repr(s) for s in ODOMETRY_STAGES)} stages): "
                         f"no Open3D comparison")

    if device:
        dev = device.get("name", "?")
        head_a = f"arlight ms [{dev}]"
        print(f"arlight device: {dev} ({device.get('type', '?')}, {device.get('driver', '?')})")
    else:
        head_a = "arlight ms"
        print("arlight: not run (--peers-only)")
    print(f"peers: host CPU, {os.cpu_count()} cores; times are medians (p10-p90) in ms; "
          f"ratio = arlight / peer (> 1: arlight is slower)")
    print()
    head = ("sequence", "stage", head_a, "peer", "peer ms", "ratio", "samples a/p")
    widths = [max(len(str(r[i])) for r in rows + [head]) for i in range(len(head))]
    right = {2, 4, 5, 6}

    def line(r):
        return "  ".join(str(c).rjust(w) if i in right else str(c).ljust(w)
                         for i, (c, w) in enumerate(zip(r, widths))).rstrip()

    print(line(head))
    print("  ".join("-" * w for w in widths))
    for r in rows:
        print(line(r))
    if notes:
        print()
        for n in notes:
            print("note: " + n)
    with open(os.path.join(outdir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
        f.write("\n")


def photometric():
    import tomllib
    try:
        cfg = tomllib.loads(sys.stdin.read())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError):
        return
    tr = cfg.get("tracking")
    if not isinstance(tr, dict):
        return
    for k, v in tr.items():
        if "photometric" in k and isinstance(v, (int, float)) and not isinstance(v, bool):
            print(v)
            return


def main(argv):
    if len(argv) == 2 and argv[0] == "check":
        return 0 if load_bench(argv[1]) is not None else 1
    if len(argv) >= 3 and argv[0] == "has":
        ar = load_bench(argv[1])
        return 0 if ar is not None and all(s in ar["stages"] for s in argv[2:]) else 1
    if len(argv) == 1 and argv[0] == "photometric":
        photometric()
        return 0
    if len(argv) >= 4 and argv[0] == "table":
        table(argv[1], argv[2], argv[3:])
        return 0
    sys.stderr.write(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

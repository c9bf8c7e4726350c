#!/usr/bin/env python3
"""ci/bench/views's table (stderr) and JSON (stdout), from its runs' timings.csv and the
present run's report.json.

usage: views_report.py DIR ROUNDS COUNT...   (DIR holds views_<COUNT>_round_<R>/, present/)
"""
import csv
import json
import statistics
import sys
from pathlib import Path

LAST = 5
# Issue 23's targets: median GPU ms of `views` at 640x480 on lavapipe, objects included.
TARGET_MS = {2: 30.0, 5: 75.0}
TARGET_RATIO = 3.0
PAPER = "none given separately (its 26-30 fps on a GTX 580 include the views)"


def last_median(run: Path) -> float:
    """Median GPU ms of the views scope over the run's last LAST frames (0: no such scope)."""
    with open(run / "timings.csv") as f:
        rows = list(csv.DictReader(f))
    frames = set(sorted({int(r["frame"]) for r in rows})[-LAST:])
    v = [float(r["gpu_ms"]) for r in rows if r["stage"] == "views" and int(r["frame"]) in frames]
    return statistics.median(v) if v else 0.0


def main() -> None:
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    d = Path(sys.argv[1])
    rounds = int(sys.argv[2])
    counts = [int(c) for c in sys.argv[3:]]
    runs = {n: [last_median(d / f"views_{n}_round_{r}") for r in range(1, rounds + 1)]
            for n in counts}
    med = {n: statistics.median(v) for n, v in runs.items()}
    out = {"last_frames": LAST, "rounds": rounds, "paper": PAPER, "views": {}}
    print(f"views GPU ms, median over the last {LAST} frames: median of the rounds (each round)",
          file=sys.stderr)
    for n in counts:
        t = TARGET_MS.get(n)
        each = " ".join(f"{v:.1f}" for v in runs[n])
        mark = "" if t is None else f"   target <= {t:.0f}: {'met' if med[n] <= t else 'NOT met'}"
        print(f"  {n:2d} view(s): {med[n]:7.1f}   ({each}){mark}", file=sys.stderr)
        out["views"][str(n)] = {"median_ms": med[n], "rounds_ms": runs[n], "target_ms": t}
    if 2 in med and 5 in med:
        # Per round (its 2 and 5 views ran one after the other), then the median of those.
        ratios = [b / a for a, b in zip(runs[2], runs[5]) if a > 0]
        if ratios:
            ratio = statistics.median(ratios)
            mark = "met" if ratio <= TARGET_RATIO else "NOT met"
            print(f"  5/2 views: {ratio:.2f}   target <= {TARGET_RATIO:.0f}: {mark}", file=sys.stderr)
            out["ratio_5_2"] = ratio
    print(f"  paper: {PAPER}", file=sys.stderr)
    report = d / "present" / "report.json"
    if report.exists():
        p = json.loads(report.read_text()).get("present", {})
        print(f"presenter: host ms per frame (median of acquire + copy + present) "
              f"{p.get('host_ms')}, {p.get('frames')} frames presented, {p.get('dropped')} dropped",
              file=sys.stderr)
        out["present"] = p
    else:
        print("presenter: skipped (no Xvfb)", file=sys.stderr)
        out["present"] = None
    json.dump(out, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()

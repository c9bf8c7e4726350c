#!/usr/bin/env python3
"""ci/bench/render's table (stderr) and JSON (stdout), from its runs' timings.csv and frames.csv.

usage: render_report.py DIR COUNT...   (DIR holds lights_<COUNT>_cull_{true,false}/)
"""
import csv
import json
import statistics
import sys
from pathlib import Path

PAPER_MS = {"objects": 3.0, "shadows": 9.0, "composite": 4.0}
STAGES = ("objects", "shadows", "composite")
LAST = 5


def last_medians(run: Path) -> dict:
    """Median GPU ms per stage over the run's last LAST frames, and its lights per frame."""
    with open(run / "timings.csv") as f:
        rows = list(csv.DictReader(f))
    frames = set(sorted({int(r["frame"]) for r in rows})[-LAST:])
    out = {}
    for s in STAGES:
        v = [float(r["gpu_ms"]) for r in rows if r["stage"] == s and int(r["frame"]) in frames]
        out[s] = statistics.median(v) if v else None
    with open(run / "frames.csv") as f:
        lights = [int(r["lights"]) for r in csv.DictReader(f)
                  if int(r["frame"]) in frames and r["lights"]]
    out["lights"] = statistics.median(lights) if lights else None
    return out


def cell(v) -> str:
    return f"{v:9.2f}" if v is not None else f"{'-':>9}"


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    root, counts = Path(sys.argv[1]), sys.argv[2:]
    result = {"frames_measured": LAST, "paper_gtx580_ms": PAPER_MS, "runs": {}}
    err = sys.stderr
    print(f"{'lights':>7} {'used':>5} |{'objects':>9}{'shadows':>9}{'brute':>9}"
          f"{'cull/brute':>11}{'composite':>10} | shadows vs the first row", file=err)
    first = None
    for n in counts:
        culled = last_medians(root / f"lights_{n}_cull_true")
        brute = last_medians(root / f"lights_{n}_cull_false")
        result["runs"][n] = {"cull": culled, "brute_force": brute}
        sh, bf = culled["shadows"], brute["shadows"]
        first = first if first is not None else sh
        ratio = f"{sh / bf:11.2f}" if sh and bf else f"{'-':>11}"
        vs = f"{sh / first:.2f}x" if sh and first else "-"
        used = culled["lights"] if culled["lights"] is not None else "-"
        print(f"{n:>7} {used:>5} |{cell(culled['objects'])}{cell(sh)}{cell(bf)}{ratio}"
              f"{cell(culled['composite']):>10} | {vs}", file=err)
    print("paper, GTX 580: objects 3, shadows 9, background (composite) 4 ms", file=err)
    json.dump(result, sys.stdout, indent=2)
    print()


if __name__ == "__main__":
    main()

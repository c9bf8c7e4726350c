#!/usr/bin/env python3
"""Resident memory of one `arlight run` over its frames: does it stop growing?

Runs `arlight run --headless` with the given arguments and, every --interval seconds, reads the
process's VmRSS and VmHWM (/proc/PID/status) and how many frames it has written (frames.csv is
flushed frame by frame), and the keyframes made so far (the largest anchor id in frames.csv).
Prints one line per --every frames and, at the end, report.json's memory section and a verdict:
the RSS growth over the last half of the frames (after the keyframe cap is reached, memory must
stop growing).

    ci/bench/memory.py --out /tmp/mem -- --set synthetic.path=two-laps \
        --set synthetic.frames=2000 --set synthetic.width=320 --set synthetic.height=240

The samples go to OUT/memory.csv (seconds, frames, keyframes made, rss MB, hwm MB).
"""

import argparse
import json
import os
import subprocess
import sys
import time


def status_mb(pid):
    """(VmRSS, VmHWM) of `pid` in MB (10^6 bytes), or None once it has gone."""
    try:
        with open(f"/proc/{pid}/status") as f:
            fields = dict(line.split(":", 1) for line in f if ":" in line)
        kb = lambda k: float(fields[k].split()[0])  # noqa: E731
        return kb("VmRSS") * 1e-3, kb("VmHWM") * 1e-3
    except (OSError, KeyError, ValueError):
        return None


def progress(csv_path):
    """Frames written and keyframes made so far (the largest anchor id + 1)."""
    try:
        with open(csv_path) as f:
            rows = f.read().splitlines()[1:]
    except OSError:
        return 0, 0
    made = 0
    for row in rows:
        last = row.rsplit(",", 1)[-1]
        if last.isdigit():
            made = max(made, int(last) + 1)
    return len(rows), made


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--binary", default="target/release/arlight")
    ap.add_argument("--out", required=True, help="the run's output folder")
    ap.add_argument("--interval", type=float, default=0.5, help="seconds between samples")
    ap.add_argument("--every", type=int, default=200, help="print a line every this many frames")
    ap.add_argument("args", nargs="*", help="more arguments for `arlight run` (after --)")
    a = ap.parse_args()
    env = dict(os.environ)
    env.setdefault("VK_DRIVER_FILES", "/usr/share/vulkan/icd.d/lvp_icd.x86_64.json")
    cmd = [a.binary, "run", "--headless", "--out", a.out, "--set", "output.depth_png=false"] + a.args
    print("running:", " ".join(cmd), flush=True)
    start = time.monotonic()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    samples = []
    printed = 0
    csv_path = os.path.join(a.out, "frames.csv")
    while proc.poll() is None:
        mem = status_mb(proc.pid)
        frames, made = progress(csv_path)
        if mem is not None:
            samples.append((time.monotonic() - start, frames, made, mem[0], mem[1]))
            if frames >= printed + a.every:
                printed = frames - frames % a.every
                print(f"frame {frames:6d}  keyframes made {made:4d}  rss {mem[0]:8.1f} MB  "
                      f"hwm {mem[1]:8.1f} MB", flush=True)
        time.sleep(a.interval)
    err = proc.stderr.read().decode(errors="replace")
    if proc.returncode != 0:
        print(f"arlight exited {proc.returncode}:\n{err}", file=sys.stderr)
        return 1
    with open(os.path.join(a.out, "memory.csv"), "w") as f:
        f.write("seconds,frames,keyframes_made,rss_mb,hwm_mb\n")
        for s in samples:
            f.write(f"{s[0]:.2f},{s[1]},{s[2]},{s[3]:.1f},{s[4]:.1f}\n")
    with open(os.path.join(a.out, "report.json")) as f:
        report = json.load(f)
    print("report.json memory:", json.dumps(report.get("memory")),
          "keyframes:", json.dumps(report.get("keyframes")))
    total = samples[-1][1] if samples else 0
    half = [s for s in samples if s[1] >= total // 2]
    if half:
        print(f"rss over the last half of the frames ({half[0][1]} -> {half[-1][1]}): "
              f"{half[0][3]:.1f} -> {half[-1][3]:.1f} MB (min {min(s[3] for s in half):.1f}, "
              f"max {max(s[3] for s in half):.1f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

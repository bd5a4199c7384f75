#!/usr/bin/env python3
"""thermovis segment against OpenCV's MOG2, side by side on the same frames and one core.

Both sides are whole processes timed from the outside: PNG decode, background subtraction and
PNG mask writes included. thermovis runs the fused pipeline on both streams (colour and
thermal); MOG2 runs on the colour stream alone, the usual single-camera baseline.

    pip install opencv-python-headless
    cargo build --release -p thermovis-cli
    python3 scripts/compare_mog2.py [--frames 300] [--preset whiteboard] [--repeat 3]

Prints a table and writes nothing outside a temporary folder.
"""
import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

MOG2_WORKER = r"""
import sys, os, cv2
cv2.setNumThreads(1)
seq, out = sys.argv[1], sys.argv[2]
names = sorted(os.listdir(os.path.join(seq, "color")))
mog = cv2.createBackgroundSubtractorMOG2(history=500, varThreshold=16, detectShadows=True)
bg = os.path.join(seq, "background", "color")
if os.path.isdir(bg):
    for n in sorted(os.listdir(bg)):
        mog.apply(cv2.imread(os.path.join(bg, n), cv2.IMREAD_COLOR))
os.makedirs(out, exist_ok=True)
for n in names:
    m = mog.apply(cv2.imread(os.path.join(seq, "color", n), cv2.IMREAD_COLOR))
    m[m < 255] = 0  # shadows (127) are background, as thermovis reports them
    cv2.imwrite(os.path.join(out, n), m)
"""


def timed(cmd, env=None):
    t = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--preset", default="whiteboard")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--thermovis", default=os.path.join(os.path.dirname(__file__), "..", "target", "release", "thermovis"))
    a = ap.parse_args()
    try:
        import cv2  # noqa: F401
    except ImportError:
        sys.exit("needs OpenCV: pip install opencv-python-headless")
    tv = os.path.abspath(a.thermovis)
    if not os.path.exists(tv):
        sys.exit(f"{tv} not found: cargo build --release -p thermovis-cli")
    one_core = ["taskset", "-c", "0"] if shutil.which("taskset") else []
    env = dict(os.environ, RAYON_NUM_THREADS="1", OMP_NUM_THREADS="1")
    with tempfile.TemporaryDirectory() as tmp:
        seq = os.path.join(tmp, "seq")
        subprocess.run([tv, "--quiet", "simulate", "scene", "--out", seq, "--preset", a.preset,
                        "--frames", str(a.frames)], check=True)
        calib = os.path.join(tmp, "calib.toml")
        subprocess.run([tv, "--quiet", "calibrate", "--color", os.path.join(seq, "calib", "color"),
                        "--thermal", os.path.join(seq, "calib", "thermal"), "--out", calib],
                       check=True, stdout=subprocess.DEVNULL)
        worker = os.path.join(tmp, "mog2.py")
        with open(worker, "w") as f:
            f.write(MOG2_WORKER)
        rows = {"thermovis segment (fused, both streams)": [], "OpenCV MOG2 (colour only)": []}
        for k in range(a.repeat):
            out = os.path.join(tmp, f"tv{k}")
            rows["thermovis segment (fused, both streams)"].append(timed(
                one_core + [tv, "--quiet", "segment", seq, "--calib", calib, "--out", out], env))
            rows["OpenCV MOG2 (colour only)"].append(timed(
                one_core + [sys.executable, worker, seq, os.path.join(tmp, f"mog{k}")], env))
        n = a.frames
        print(f"{a.preset}, {n} frames (plus the background frames), one core, best of {a.repeat}")
        print(f"{'':42} {'seconds':>8} {'frames/s':>9}")
        best = {k: min(v) for k, v in rows.items()}
        for k, s in best.items():
            print(f"{k:42} {s:8.2f} {n / s:9.1f}")
        tv_s, cv_s = best.values()
        print(f"thermovis is {cv_s / tv_s:.2f}x the speed of MOG2")


if __name__ == "__main__":
    main()

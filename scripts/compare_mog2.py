#!/usr/bin/env python3
"""thermovis segment against OpenCV's MOG2, side by side on the same frames and one core.

Both sides are whole processes timed from the outside: PNG decode, background subtraction and
PNG mask writes included. thermovis runs the fused pipeline on both streams (colour and
thermal); MOG2 runs on the colour stream alone, the usual single-camera baseline.

    pip install opencv-python-headless
    cargo build --release -p thermovis-cli
    python3 scripts/compare_mog2.py [--frames 300] [--preset whiteboard] [--repeat 3]

Each side is also timed on the background frames and the first frame alone: its fixed
start-up (for MOG2 mostly the Python interpreter and the OpenCV import, about a quarter of a
second; for thermovis training its models), and from that its cost per frame after start-up.
The whole-process ratio grows with the frame count as MOG2's start-up is shared out; the
per-frame ratio is the one a long run approaches (on frames like these).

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
        # The start-up sequence: the same background frames and only the first frame.
        first = os.path.join(tmp, "first")
        os.makedirs(first)
        if os.path.isdir(os.path.join(seq, "background")):
            shutil.copytree(os.path.join(seq, "background"), os.path.join(first, "background"))
        for stream in ("color", "thermal"):
            os.makedirs(os.path.join(first, stream))
            name = sorted(os.listdir(os.path.join(seq, stream)))[0]
            shutil.copy(os.path.join(seq, stream, name), os.path.join(first, stream, name))
        sides = {
            "thermovis segment (fused, both streams)":
                lambda s, out: [tv, "--quiet", "segment", s, "--calib", calib, "--out", out],
            "OpenCV MOG2 (colour only)": lambda s, out: [sys.executable, worker, s, out],
        }
        rows = {k: ([], []) for k in sides}
        # Interleaved, so that the machine's drifts in speed fall on both sides alike.
        for k in range(a.repeat):
            for j, (name, cmd) in enumerate(sides.items()):
                full, start = rows[name]
                full.append(timed(one_core + cmd(seq, os.path.join(tmp, f"full{j}_{k}")), env))
                start.append(timed(one_core + cmd(first, os.path.join(tmp, f"first{j}_{k}")), env))
        n = a.frames
        print(f"{a.preset}, {n} frames (plus the background frames), one core, best of {a.repeat}")
        print(f"{'':42} {'seconds':>8} {'frames/s':>9} {'start-up s':>11} {'ms/frame after':>15}")
        best = {}
        for name, (full, start) in rows.items():
            t, t0 = min(full), min(start)
            per = (t - t0) / max(n - 1, 1)
            best[name] = (t, per)
            print(f"{name:42} {t:8.2f} {n / t:9.1f} {t0:11.3f} {1e3 * per:15.3f}")
        (tv_s, tv_per), (cv_s, cv_per) = best.values()
        # With one frame, or timings within the noise, there is no cost a frame to compare.
        per = f"{cv_per / tv_per:.2f}x" if n > 1 and tv_per > 0 and cv_per > 0 else "-"
        print(f"thermovis is {cv_s / tv_s:.2f}x the speed of MOG2 (whole processes), "
              f"{per} per frame after start-up")


if __name__ == "__main__":
    main()

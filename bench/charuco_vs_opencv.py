"""ChArUco corners: stereodist's detector against OpenCV's CharucoDetector on the same
renders with known truth (the pictures of crates/stereodist-calibrate/tests/charuco.rs).

    python3 bench/charuco_vs_opencv.py

Renders through `cargo run --release --example charuco_corners`, then for each picture
counts the corners each detector finds and their error against the true projection
(RMS, 95th percentile, worst), and the ids OpenCV gives that stereodist does not, and
the reverse.
"""

import csv
import os
import subprocess
import sys
import tempfile

import cv2
import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def read(path):
    out = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            out[(row["picture"], int(row["id"]))] = (float(row["x_px"]), float(row["y_px"]))
    return out


def stats(found, truth):
    e = np.array([np.hypot(p[0] - truth[k][0], p[1] - truth[k][1]) for k, p in found.items() if k in truth])
    return len(found), np.sqrt((e**2).mean()), np.percentile(e, 95), e.max()


def main():
    out = tempfile.mkdtemp(prefix="charuco_bench_")
    subprocess.run(
        ["cargo", "run", "-q", "--release", "-p", "stereodist-calibrate", "--example", "charuco_corners", "--", out],
        cwd=ROOT,
        check=True,
    )
    truth = read(os.path.join(out, "truth.csv"))
    ours = read(os.path.join(out, "ours.csv"))
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    board = cv2.aruco.CharucoBoard((10, 7), 0.04, 0.03, d)
    det = cv2.aruco.CharucoDetector(board)
    theirs = {}
    pictures = sorted({k[0] for k in truth})
    for name in pictures:
        img = cv2.imread(os.path.join(out, name), cv2.IMREAD_GRAYSCALE)
        corners, ids, _, _ = det.detectBoard(img)
        if ids is None:
            continue
        for c, i in zip(corners.reshape(-1, 2), ids.ravel()):
            # OpenCV's pixel centres are whole numbers too.
            theirs[(name, int(i))] = (float(c[0]), float(c[1]))
    print(f"{len(pictures)} pictures, {len(truth)} corners inside them")
    print("detector     corners  rms_px  p95_px  worst_px")
    for label, found in [("stereodist", ours), ("opencv", theirs)]:
        n, rms, p95, worst = stats(found, truth)
        print(f"{label:<12} {n:7d}  {rms:6.3f}  {p95:6.3f}  {worst:8.3f}")
    shared = set(ours) & set(theirs)
    print(f"shared {len(shared)}; only stereodist {len(set(ours) - set(theirs))}; only opencv {len(set(theirs) - set(ours))}")
    sub_o = {k: ours[k] for k in shared}
    sub_t = {k: theirs[k] for k in shared}
    for label, found in [("stereodist", sub_o), ("opencv", sub_t)]:
        n, rms, p95, worst = stats(found, truth)
        print(f"on shared: {label:<12} rms {rms:.3f} px, p95 {p95:.3f} px, worst {worst:.3f} px")


if __name__ == "__main__":
    sys.exit(main())

#!/usr/bin/env python3
"""stereodist calibrate against OpenCV (calibrateCamera + stereoCalibrate, through
../shared/bench/peer_opencv.py calib) on the same rendered chessboard pairs with a
known rig, side by side; and on OpenCV's real sample pairs, the reprojection RMS.

  python3 bench/calibrate_vs_opencv.py [--pairs 14] [--scale 1] [--work DIR] [--model fisheye]

Needs `pip install opencv-python-headless numpy pillow`. Renders with
`cargo run --release -p stereodist-calibrate --example render_boards` (1280x800 at
scale 1, 14 pairs, tilts up to 35 degrees, 0.45-1 m, noise 2 grey levels), then
runs the release `stereodist calibrate` (timed) and the OpenCV peer on the pictures,
reads both written YAML files and the truth with cv2.FileStorage, and prints each
parameter's error. Ours is printed with its reported one-sigma so you can see whether
the sigma covers the error.

--model fisheye renders through equidistant lenses (f = 600 px at scale 1, 120 degrees
across the picture, cv::fisheye coefficients), runs `stereodist calibrate --model
fisheye`, and compares with cv2.fisheye.calibrate per camera + cv2.fisheye.stereoCalibrate
(intrinsics fixed, as the pinhole peer does) on OpenCV's corners of the same pictures.
"""
import argparse, os, re, subprocess, sys, time, resource
import numpy as np
import cv2

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PEER = os.path.join(ROOT, "..", "shared", "bench", "peer_opencv.py")
BIN = os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "stereodist")


def read(path):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    assert fs.isOpened(), path
    d = {k: fs.getNode(k).mat() for k in ("K1", "D1", "K2", "D2", "R", "T")}
    d["fisheye_model"] = fs.getNode("fisheye_model").real()
    fs.release()
    d["D1"] = d["D1"].ravel(); d["D2"] = d["D2"].ravel(); d["T"] = d["T"].ravel()
    return d


def angle_deg(ra, rb):
    r = ra @ rb.T
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


def sigmas(text):
    """Our printed one-sigma per parameter: {('left','fx'): s, ...}, baseline, rotation."""
    out, cam = {}, None
    for line in text.splitlines():
        m = re.match(r"(left|right) camera:", line)
        if m:
            cam = m.group(1); continue
        m = re.match(r"\s+(fx|fy|cx|cy|k1|k2|p1|p2|k3|k4)\s+(\S+) ± (\S+)", line)
        if m and cam:
            out[(cam, m.group(1))] = float(m.group(3))
        m = re.match(r"baseline: \S+ ± (\S+) m", line)
        if m:
            out["baseline"] = float(m.group(1))
        m = re.match(r"rotation: .*± \((\S+)°, (\S+)°, (\S+)°\)", line)
        if m:
            out["rotation"] = float(np.linalg.norm([float(m.group(i)) for i in (1, 2, 3)]))
        m = re.match(r"rms_px: (\S+)", line)
        if m:
            out["rms"] = float(m.group(1))
    return out


def opencv_fisheye(renders, square, yml):
    """cv2.fisheye.calibrate per camera, then cv2.fisheye.stereoCalibrate with the
    intrinsics fixed, on OpenCV's corners (findChessboardCorners + cornerSubPix); writes
    `yml` as a cv2.fisheye user would (D as 4x1, fisheye_model: 1). Returns the stereo
    RMS and the pairs used (views whose mono RMS is over 3x the median dropped first)."""
    cols, rows = 9, 6
    objp = np.zeros((rows * cols, 1, 3), np.float64)
    objp[:, 0, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    O, PL, PR, size = [], [], [], None
    for lf in sorted(f for f in os.listdir(renders) if f.startswith("left") and f.endswith(".png")):
        gl = cv2.imread(os.path.join(renders, lf), 0)
        gr = cv2.imread(os.path.join(renders, lf.replace("left", "right", 1)), 0)
        size = gl.shape[::-1]
        okl, cl = cv2.findChessboardCorners(gl, (cols, rows))
        okr, cr = cv2.findChessboardCorners(gr, (cols, rows))
        if not (okl and okr):
            continue
        cl = cv2.cornerSubPix(gl, cl, (11, 11), (-1, -1), crit)
        cr = cv2.cornerSubPix(gr, cr, (11, 11), (-1, -1), crit)
        O.append(objp.reshape(1, -1, 3)); PL.append(cl.reshape(1, -1, 2).astype(np.float64)); PR.append(cr.reshape(1, -1, 2).astype(np.float64))
    flags = cv2.fisheye.CALIB_RECOMPUTE_EXTRINSIC | cv2.fisheye.CALIB_FIX_SKEW
    term = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)

    def mono(P):
        _, K, D, rv, tv = cv2.fisheye.calibrate(O, P, size, None, None, flags=flags, criteria=term)
        errs = [np.sqrt(np.mean(np.sum((cv2.fisheye.projectPoints(o, r, t, K, D)[0] - p).reshape(-1, 2) ** 2, 1)))
                for o, p, r, t in zip(O, P, rv, tv)]
        return K, D, np.array(errs)

    # cv2.fisheye has no outlier rejection: a view whose corners OpenCV misfound
    # (3.8 px in the default renders) pulls every parameter. Drop the views over 3x
    # the median view's RMS in either camera, as stereodist does, and fit again.
    _, _, el = mono(PL)
    _, _, er = mono(PR)
    keep = [i for i in range(len(O)) if el[i] <= 3 * np.median(el) and er[i] <= 3 * np.median(er)]
    dropped = len(O) - len(keep)
    O, PL, PR = [O[i] for i in keep], [PL[i] for i in keep], [PR[i] for i in keep]
    K1, D1, _ = mono(PL)
    K2, D2, _ = mono(PR)
    out = cv2.fisheye.stereoCalibrate(O, PL, PR, K1, D1, K2, D2, size,
                                      flags=cv2.fisheye.CALIB_FIX_INTRINSIC, criteria=term)
    rms, K1, D1, K2, D2, Rm, T = out[:7]
    R1, R2, P1, P2, Q = cv2.fisheye.stereoRectify(K1, D1, K2, D2, size, Rm, T, cv2.CALIB_ZERO_DISPARITY)
    fs = cv2.FileStorage(yml, cv2.FILE_STORAGE_WRITE)
    for k, v in dict(K1=K1, D1=D1.reshape(4, 1), K2=K2, D2=D2.reshape(4, 1), R=Rm, T=T.reshape(3, 1),
                     R1=R1, R2=R2, P1=P1, P2=P2, Q=Q).items():
        fs.write(k, v)
    fs.write("image_width", size[0]); fs.write("image_height", size[1]); fs.write("fisheye_model", 1)
    fs.release()
    return rms, f"{len(O)} ({dropped} dropped as outliers)"


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--pairs", type=int, default=14)
    p.add_argument("--scale", type=float, default=1.0)
    p.add_argument("--work", default=os.path.join(ROOT, "target", "bench-calibrate"))
    p.add_argument("--model", choices=("pinhole", "fisheye"), default="pinhole")
    a = p.parse_args()
    fisheye = a.model == "fisheye"
    renders = os.path.join(a.work, "renders-" + a.model)
    subprocess.run(["cargo", "build", "--release", "-q", "-p", "stereodist-cli"], cwd=ROOT, check=True)
    subprocess.run(["cargo", "run", "--release", "-q", "-p", "stereodist-calibrate", "--example", "render_boards",
                    "--", renders, str(a.pairs), str(a.scale), a.model], cwd=ROOT, check=True)
    ours_yml = os.path.join(a.work, "ours.yml"); ocv_yml = os.path.join(a.work, "opencv.yml")

    r0 = resource.getrusage(resource.RUSAGE_CHILDREN); t0 = time.time()
    ours = subprocess.run([BIN, "calibrate", renders, "--board", "9x6", "--square", "40mm", "-o", ours_yml,
                           "--model", a.model], capture_output=True, text=True)
    t_ours = time.time() - t0; r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_ours = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if ours.returncode != 0:
        sys.exit(ours.stderr)
    t0 = time.time()
    if fisheye:
        s0 = resource.getrusage(resource.RUSAGE_SELF)
        ocv_rms, ocv_used = opencv_fisheye(renders, 0.04, ocv_yml)
        s1 = resource.getrusage(resource.RUSAGE_SELF)
        t_ocv = time.time() - t0
        cpu_ocv = (s1.ru_utime - s0.ru_utime) + (s1.ru_stime - s0.ru_stime)
    else:
        ocv = subprocess.run([sys.executable, PEER, "calib", renders, "--square", "0.04", "--yml", ocv_yml],
                             capture_output=True, text=True, check=True)
        t_ocv = time.time() - t0; r2 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu_ocv = (r2.ru_utime - r1.ru_utime) + (r2.ru_stime - r1.ru_stime)
        ocv_rms = float(re.search(r"stereo_rms_px: (\S+)", ocv.stdout).group(1))
        ocv_used = re.search(r"pairs_used: (\d+)", ocv.stdout).group(1)
    sig = sigmas(ours.stdout)
    ours_used = re.search(r"(\d+) views used of (\d+)", ours.stdout).group(1)

    t, o, c = read(os.path.join(renders, "truth.yml")), read(ours_yml), read(ocv_yml)
    if fisheye:
        # What a cv2.fisheye user does with the file: K, D (4x1) straight into cv2.fisheye.
        assert o["fisheye_model"] == 1 and o["D1"].size == 4, ours_yml
        cv2.fisheye.undistortPoints(np.array([[[640.0, 400.0]]]), o["K1"], o["D1"].reshape(4, 1))
    rows = []
    for cam, K, D in (("left", "K1", "D1"), ("right", "K2", "D2")):
        for name, (i, j) in (("fx", (0, 0)), ("fy", (1, 1)), ("cx", (0, 2)), ("cy", (1, 2))):
            tv = t[K][i, j]
            eo, ec = o[K][i, j] - tv, c[K][i, j] - tv
            if name.startswith("f"):
                rows.append((f"{cam} {name} error %", 100 * eo / tv, 100 * ec / tv, 100 * sig[(cam, name)] / tv))
            else:
                rows.append((f"{cam} {name} error px", eo, ec, sig[(cam, name)]))
        for k, name in enumerate(("k1", "k2", "k3", "k4") if fisheye else ("k1", "k2", "p1", "p2")):
            rows.append((f"{cam} {name} error", o[D][k] - t[D][k], c[D][k] - t[D][k], sig[(cam, name)]))
    bt = np.linalg.norm(t["T"])
    rows.append(("baseline error %", 100 * (np.linalg.norm(o["T"]) - bt) / bt,
                 100 * (np.linalg.norm(c["T"]) - bt) / bt, 100 * sig["baseline"] / bt))
    rows.append(("rotation error deg", angle_deg(o["R"], t["R"]), angle_deg(c["R"], t["R"]), sig["rotation"]))
    print(f"{a.pairs} rendered pairs ({a.model}), {int(1280 * a.scale)}x{int(800 * a.scale)} px; pairs used: ours {ours_used}, OpenCV {ocv_used}")
    print(f"{'':24} {'ours':>12} {'OpenCV':>12} {'ours sigma':>12}")
    print(f"{'reprojection RMS px':24} {sig['rms']:12.4f} {ocv_rms:12.4f}")
    for name, a1, a2, s in rows:
        print(f"{name:24} {a1:12.6f} {a2:12.6f} {s:12.6f}")
    print(f"{'time s (wall)':24} {t_ours:12.2f} {t_ocv:12.2f}")
    print(f"{'time s (cpu)':24} {cpu_ours:12.2f} {cpu_ocv:12.2f}")
    # The real pairs: reprojection RMS only (no truth).
    real = os.path.join(ROOT, "..", "shared", "data", "calibration", "opencv_chessboard")
    if os.path.isdir(real) and not fisheye:
        ro = subprocess.run([BIN, "calibrate", real, "--board", "9x6", "--square", "25mm", "--k3"],
                            capture_output=True, text=True, check=True)
        rc = subprocess.run([sys.executable, PEER, "calib", real, "--square", "0.025"],
                            capture_output=True, text=True, check=True)
        real_ocv = float(re.search(r"stereo_rms_px: (\S+)", rc.stdout).group(1))
        print(f"{'real pairs RMS px':24} {sigmas(ro.stdout)['rms']:12.4f} {real_ocv:12.4f}")


if __name__ == "__main__":
    main()

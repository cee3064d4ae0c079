#!/usr/bin/env python3
"""Wall time of `stereodist depth` without a range against the case's own range (min of
--runs runs each, interleaved), on the shared cases' picture files, and the processes'
CPU time (user + system, median), which a busy machine disturbs less than the wall time
(most of a small case's wall time is spent waiting for its files to reach the disk).
  python3 bench/auto_range_depth.py [--bin target/release/stereodist] [--runs 3] [--cases tsukuba cones]
"""
import argparse, resource, statistics, subprocess, tempfile, time

D = "../shared/data"
CASES = [  # left, right, the case's range (as `stereodist eval`: 0..ndisp-1)
    ("Motorcycle", f"{D}/middlebury/2014Q/Motorcycle/im0.png", f"{D}/middlebury/2014Q/Motorcycle/im1.png", 79),
    ("Cloth3", f"{D}/middlebury/2005-2006H/Cloth3/view1.png", f"{D}/middlebury/2005-2006H/Cloth3/view5.png", 127),
    ("Reindeer", f"{D}/middlebury/2005-2006H/Reindeer/view1.png", f"{D}/middlebury/2005-2006H/Reindeer/view5.png", 127),
    ("Wood2", f"{D}/middlebury/2005-2006H/Wood2/view1.png", f"{D}/middlebury/2005-2006H/Wood2/view5.png", 127),
    ("cones", f"{D}/middlebury/2003Q/cones/im2.png", f"{D}/middlebury/2003Q/cones/im6.png", 63),
    ("tsukuba", f"{D}/middlebury/2001/tsukuba/tsukuba_l.png", f"{D}/middlebury/2001/tsukuba/tsukuba_r.png", 15),
    ("kitti/000000_10", f"{D}/kitti/2015/training/image_2/000000_10.png", f"{D}/kitti/2015/training/image_3/000000_10.png", 127),
    ("kitti/000001_10", f"{D}/kitti/2015/training/image_2/000001_10.png", f"{D}/kitti/2015/training/image_3/000001_10.png", 127),
]

p = argparse.ArgumentParser()
p.add_argument("--bin", default="target/release/stereodist")
p.add_argument("--runs", type=int, default=3)
p.add_argument("--cases", nargs="*", help="names of the cases to run (default: all)")
a = p.parse_args()


def cpu():
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


with tempfile.TemporaryDirectory() as out:
    for name, l, r, nd in [c for c in CASES if not a.cases or c[0] in a.cases]:
        base = [a.bin, "depth", l, r, "--focal-px", "1000", "--baseline", "1m", "-o", out]
        best = {"manual": 1e9, "auto": 1e9}
        used = {"manual": [], "auto": []}
        line = ""
        for _ in range(a.runs):
            for k, extra in (("manual", ["--max-disp", str(nd)]), ("auto", [])):
                t, c = time.perf_counter(), cpu()
                o = subprocess.run(base + extra, capture_output=True, text=True, check=True)
                best[k] = min(best[k], time.perf_counter() - t)
                used[k].append(cpu() - c)
                if k == "auto":
                    line = next(s for s in o.stdout.splitlines() if s.startswith("disparity range"))
        cm, ca = (statistics.median(used[k]) for k in ("manual", "auto"))
        print(f"{name}: manual {1000 * best['manual']:.0f} ms, auto {1000 * best['auto']:.0f} ms, "
              f"ratio {best['auto'] / best['manual']:.2f}; CPU {1000 * cm:.0f} / {1000 * ca:.0f} ms, "
              f"ratio {ca / cm:.2f} ({line})")

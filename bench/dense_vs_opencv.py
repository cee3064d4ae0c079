#!/usr/bin/env python3
"""Dense disparity, ours against OpenCV, every case of ../shared/data, one run.

  python3 bench/dense_vs_opencv.py [--runs 5] [--rounds 1] [--threads 2]
                                   [--bin target/release/stereodist]
                                   [--method sgm|bm|both] [--cases NAME,...] [--json OUT]

For each case: `stereodist eval CASE --method M --threads N` and
`../shared/bench/peer_opencv.py dense CASE --method M --threads N`, alternating, each
under /usr/bin/time for its peak resident memory (of the whole process: decoding,
truth and scoring included, for both). Prints one table: median time of each, their
ratio (ours / OpenCV), bad-2 filled % (Middlebury) or D1 filled % (KITTI) of each,
and peak RSS. Times are comparable only within one run on a quiet machine; the load
average is printed with the table. With `--rounds R` the whole table is measured R
times and each case's line gives the medians over the rounds: of each side's time
and of the round-by-round ratio (on a shared machine a single round's ratio moves
by ±15 % or more).
"""
import argparse, json, os, re, statistics, subprocess, sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.path.join(ROOT, "..", "shared", "data")
PEER = os.path.join(ROOT, "..", "shared", "bench", "peer_opencv.py")
KITTI = os.path.join(DATA, "kitti", "2015", "training")
CASES = {
    "motorcycle": os.path.join(DATA, "middlebury/2014Q/Motorcycle"),
    "cloth3": os.path.join(DATA, "middlebury/2005-2006H/Cloth3"),
    "reindeer": os.path.join(DATA, "middlebury/2005-2006H/Reindeer"),
    "wood2": os.path.join(DATA, "middlebury/2005-2006H/Wood2"),
    "cones": os.path.join(DATA, "middlebury/2003Q/cones"),
    "tsukuba": os.path.join(DATA, "middlebury/2001/tsukuba"),
    "kitti_000000": f"KITTI:{KITTI}:000000_10",
    "kitti_000001": f"KITTI:{KITTI}:000001_10",
}


def timed(cmd):
    """Runs cmd under /usr/bin/time -v: (stdout, peak RSS in MB)."""
    p = subprocess.run(["/usr/bin/time", "-v"] + cmd, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{p.stderr}")
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
    return p.stdout, int(rss.group(1)) / 1024 if rss else float("nan")


def metrics(text):
    return {k: float(v) for k, v in re.findall(r"^(\S+): (\S+)$", text, re.M)}


def show(row, extra=""):
    print(f"{row['case']:13} {row['method']:3}  {row['ours_ms']:8.1f} ms / {row['cv_ms']:8.1f} ms = {row['ratio']:.2f}  "
          f"{row['metric']} {row['ours_err']:5.2f} / {row['cv_err']:5.2f} %  "
          f"RSS {row['ours_rss_mb']:6.0f} / {row['cv_rss_mb']:6.0f} MB{extra}", flush=True)


def measure(a, methods, pairs):
    """One round: every case and method, ours then OpenCV."""
    rows = []
    for name in a.cases.split(","):
        spec = CASES[name]
        kitti = spec.startswith("KITTI:")
        metric = "d1_filled_pct" if kitti else "bad2_filled_pct"
        for m in methods:
            ours_m, cv_m = pairs[m]
            o_txt, o_rss = timed([a.bin, "eval", spec, "--method", ours_m,
                                  "--runs", str(a.runs), "--threads", str(a.threads)])
            c_txt, c_rss = timed([sys.executable, PEER, "dense", spec, "--method", cv_m,
                                  "--runs", str(a.runs), "--threads", str(a.threads)])
            o, c = metrics(o_txt), metrics(c_txt)
            row = {
                "case": name, "method": m,
                "ours_ms": o[f"{ours_m}.time_ms_median"], "cv_ms": c[f"opencv_{cv_m}.time_ms_median"],
                "metric": metric.split("_")[0],
                "ours_err": o[f"{ours_m}.{metric}"], "cv_err": c[f"opencv_{cv_m}.{metric}"],
                "ours_rss_mb": o_rss, "cv_rss_mb": c_rss,
            }
            row["ratio"] = row["ours_ms"] / row["cv_ms"]
            rows.append(row)
            show(row)
    return rows


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/stereodist"))
    ap.add_argument("--method", default="both", choices=["sgm", "bm", "both"])
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--json")
    a = ap.parse_args()
    pairs = {"sgm": ("sgm", "sgbm"), "bm": ("bm", "bm")}
    methods = ["sgm", "bm"] if a.method == "both" else [a.method]
    load = open("/proc/loadavg").read().split()[:3]
    rounds = []
    for r in range(a.rounds):
        if a.rounds > 1:
            print(f"round {r + 1} of {a.rounds}", flush=True)
        rounds.append(measure(a, methods, pairs))
    rows = rounds[0]
    if a.rounds > 1:
        rows = []
        print(f"medians over {a.rounds} rounds:")
        for i, first in enumerate(rounds[0]):
            row = dict(first)
            for k in ("ours_ms", "cv_ms", "ratio", "ours_rss_mb", "cv_rss_mb"):
                row[k] = statistics.median(rnd[i][k] for rnd in rounds)
            row["ratio_range"] = [min(rnd[i]["ratio"] for rnd in rounds),
                                  max(rnd[i]["ratio"] for rnd in rounds)]
            rows.append(row)
            show(row, f"  (ratios {row['ratio_range'][0]:.2f}-{row['ratio_range'][1]:.2f})")
    load_end = open("/proc/loadavg").read().split()[:3]
    print(f"load average at start {' '.join(load)}, at end {' '.join(load_end)}; threads {a.threads}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"load_start": load, "load_end": load_end, "threads": a.threads,
                       "rounds": a.rounds, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()

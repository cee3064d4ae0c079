#!/usr/bin/env python3
"""How SGM's time and memory grow with the picture (0.5 to 12 MP) and with threads.

  python3 bench/scaling.py [--rounds 1] [--bin target/release/stereodist] [--out bench/scaling]

Upscales Middlebury 2014 Motorcycle (as bench/large_pair.py, disparity range scaled
with it, so each size is the same scene seen by a camera of more pixels), runs
`stereodist eval --method sgm` (median of 1 to 9 runs, more for the small sizes) at each size with 1 and 2 threads under
/usr/bin/time, and writes OUT.md (a table) and OUT.png (time and peak RSS against
megapixels). Times are of the matching alone (eval's median), RSS of the whole
process (pictures and truth included). With `--rounds R` each size runs 1 and 2
threads alternately R times and the table takes the medians (a single run on a
shared machine can move by more than the speed-up being measured).
"""
import argparse, json, math, os, shutil, statistics, subprocess, sys, tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from large_pair import make_case, timed, metrics, ROOT  # noqa: E402

SCALES = [1.165, 2.0, 3.0, 4.0, 5.7]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target/release/stereodist"))
    ap.add_argument("--out", default=os.path.join(ROOT, "bench", "scaling"))
    ap.add_argument("--scales", default=",".join(map(str, SCALES)))
    ap.add_argument("--rounds", type=int, default=1)
    a = ap.parse_args()
    rows = []
    load0 = open("/proc/loadavg").read().split()[:3]
    for scale in map(float, a.scales.split(",")):
        tmp = tempfile.mkdtemp(prefix="stereodist-scaling-")
        try:
            case = os.path.join(tmp, "Motorcycle_x%g" % scale)
            w, h = make_case(case, scale)
            nd = -(-math.ceil(70 * scale) // 16) * 16
            row = {"scale": scale, "width": w, "height": h, "mp": w * h / 1e6, "ndisp": nd}
            runs = {1: [], 2: []}
            # Small sizes take the median of several runs per call: one run of 50 ms
            # moves by more than the speed-up being measured.
            per_call = max(1, min(9, round(6 / row["mp"])))
            row["runs_per_call"] = per_call
            for _ in range(a.rounds):
                for t in (1, 2):
                    txt, rss, _ = timed([a.bin, "eval", case, "--method", "sgm", "--ndisp", str(nd),
                                         "--runs", str(per_call), "--threads", str(t)])
                    m = metrics(txt)
                    runs[t].append(m["sgm.time_ms_median"])
                    row[f"rss_mb_{t}"] = max(rss, row.get(f"rss_mb_{t}", 0))
                    row["bad2"] = m["sgm.bad2_filled_pct"]
            for t in (1, 2):
                row[f"ms_{t}"] = statistics.median(runs[t])
                row[f"runs_ms_{t}"] = runs[t]
            # Each round's 1- and 2-thread runs are back to back: the median of the
            # rounds' ratios is steadier than the ratio of the medians.
            row["speedup"] = statistics.median(a1 / a2 for a1, a2 in zip(runs[1], runs[2]))
            rows.append(row)
            print(f"{w}x{h} {row['mp']:.1f} MP, {nd} disp: 1 thread {row['ms_1']:.0f} ms, "
                  f"2 threads {row['ms_2']:.0f} ms (×{row['speedup']:.2f}), peak RSS {row['rss_mb_2']:.0f} MB",
                  flush=True)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
    load1 = open("/proc/loadavg").read().split()[:3]
    with open(a.out + ".json", "w") as f:
        json.dump({"load_start": load0, "load_end": load1, "rounds": a.rounds, "rows": rows}, f, indent=1)
    with open(a.out + ".md", "w") as f:
        f.write("| size | MP | disparities | 1 thread, s | 2 threads, s | speed-up | peak RSS (2 threads), MB | ns / (pixel·disparity), 2 threads |\n")
        f.write("|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            f.write(f"| {r['width']}×{r['height']} | {r['mp']:.1f} | {r['ndisp']} | {r['ms_1'] / 1000:.2f} | "
                    f"{r['ms_2'] / 1000:.2f} | {r['speedup']:.2f} | {r['rss_mb_2']:.0f} | "
                    f"{r['ms_2'] * 1e6 / (r['width'] * r['height'] * r['ndisp']):.2f} |\n")
        f.write(f"\nMedians of {a.rounds} rounds, each running 1 then 2 threads (at each size eval's median of "
                f"{', '.join(str(r['runs_per_call']) for r in rows)} runs per call, smallest size first); "
                f"the speed-up is the median of the rounds' ratios. "
                f"Load average (1, 5, 15 min) at start {' '.join(load0)}, at end {' '.join(load1)} "
                f"(2 cores, shared).\n")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no plot")
        return
    mp = [r["mp"] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(10, 4))
    ax[0].plot(mp, [r["ms_1"] / 1000 for r in rows], "o-", label="1 thread")
    ax[0].plot(mp, [r["ms_2"] / 1000 for r in rows], "o-", label="2 threads")
    ax[0].set_xlabel("megapixels (disparities scale with the width)")
    ax[0].set_ylabel("SGM matching time, s")
    ax[0].legend()
    ax[0].grid(alpha=0.3)
    ax[1].plot(mp, [r["rss_mb_2"] for r in rows], "o-", color="C2")
    ax[1].set_xlabel("megapixels")
    ax[1].set_ylabel("peak resident memory of eval, MB")
    ax[1].grid(alpha=0.3)
    fig.suptitle("stereodist SGM, Motorcycle upscaled (bench/scaling.py)")
    fig.tight_layout()
    fig.savefig(a.out + ".png", dpi=90)


if __name__ == "__main__":
    main()

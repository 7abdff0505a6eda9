#!/usr/bin/env python3
"""Summarises `fusedep eval` runs (results.json) as one Markdown table.

    scripts/planner-table.py [--baseline delay] LABEL=RESULTS.json ...

One row per run and planner: mean PSNR, SSIM and mean DeltaE76 over the images, and for every
planner but the baseline the images where it is at least as good as the baseline on each metric
and on all three (ties count), out of the images both printed. The nozzle grid of docs/learning.md
("Any nozzle") and the size table of `make eval-learned` are made with it.
"""
import json
import math
import sys


def load(path):
    with open(path) as f:
        return json.load(f)


def wins(images, planner, baseline):
    both = psnr = ssim = de = every = 0
    for image in images:
        res = image.get("results", {})
        if planner not in res or baseline not in res:
            continue
        a, b = res[planner], res[baseline]
        both += 1
        p = a["psnr"] is None or (b["psnr"] is not None and a["psnr"] >= b["psnr"])
        has_ssim = a["ssim"] is not None and b["ssim"] is not None
        s = (not has_ssim) or a["ssim"] >= b["ssim"]
        d = a["de76"] <= b["de76"]
        psnr += p
        ssim += s
        de += d
        every += p and s and d
    return both, psnr, ssim, de, every


def main(argv):
    baseline = "delay"
    runs = []
    i = 0
    while i < len(argv):
        if argv[i] == "--baseline":
            baseline = argv[i + 1]
            i += 2
            continue
        label, _, path = argv[i].partition("=")
        if not path:
            sys.exit(f"planner-table: expected LABEL=RESULTS.json, got {argv[i]!r}")
        runs.append((label, load(path)))
        i += 1
    if not runs:
        sys.exit(__doc__)
    print(f"| run | planner | PSNR (dB) | SSIM | mean ΔE76 | ≥ {baseline}: PSNR | SSIM | ΔE76 | all three | images |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for label, r in runs:
        for planner in r["controllers"]:
            s = r["summary"].get(planner)
            if not s:
                continue
            cell = lambda k, d: "–" if s[k]["mean"] is None or (isinstance(s[k]["mean"], float) and math.isnan(s[k]["mean"])) else f"{s[k]['mean']:.{d}f}"
            if planner == baseline:
                w = "| – | – | – | – |"
                n = s["images"]
            else:
                n, p, ss, d, a = wins(r["images"], planner, baseline)
                w = f"| {p} | {ss} | {d} | {a} |"
            print(f"| {label} | {planner} | {cell('psnr', 2)} | {cell('ssim', 4)} | {cell('de76', 3)} {w} {n} |")


if __name__ == "__main__":
    main(sys.argv[1:])

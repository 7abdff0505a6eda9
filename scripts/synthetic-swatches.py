#!/usr/bin/env python3
"""Fills a SWATCHES.csv template with colours "measured" from a known two-constant
Kubelka-Munk model, to try `fusedep calibrate colors` without a printer or a colorimeter.

The true model: each material of START.json with its pure reflectance moved by a random factor
in [exp(-0.3), exp(0.3)] per linear-sRGB channel and a scattering drawn log-uniformly in
[0.2, 5] per channel (the start has scattering 1: single-constant). Each swatch's colour is
that model's CIELAB (D65) plus Gaussian noise of --sigma in L*, a* and b*.

  scripts/synthetic-swatches.py TEMPLATE.csv START.json OUT_DIR [--sigma 0.3] [--seed 1]

(START.json must give every material as 'reflectance', as the shipped files do.)

writes OUT_DIR/SWATCHES.csv (the template's rows), OUT_DIR/test.csv (--test-count random
mixtures of one to three materials, for --test) and OUT_DIR/truth.json (the true materials).
"""
import argparse
import csv
import json
import math
import os
import random

# Linear sRGB -> XYZ (IEC 61966-2-1, D65), as src/color/color_space.h.
M = [[0.4123907992659595, 0.3575843393838780, 0.1804807884018343],
     [0.2126390058715104, 0.7151686787677559, 0.0721923153607337],
     [0.0193308187155918, 0.1191947797946259, 0.9505321522496606]]
WHITE = [sum(row) for row in M]
D = 6.0 / 29.0


def lab_of_linear(rgb):
    t = [sum(M[i][j] * rgb[j] for j in range(3)) / WHITE[i] for i in range(3)]
    f = [x ** (1 / 3) if x > D ** 3 else x / (3 * D * D) + 4.0 / 29.0 for x in t]
    return [116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])]


def mixture_lab(w, k, s):
    rgb = []
    for c in range(3):
        kk = sum(w[i] * k[i][c] for i in range(len(w)))
        ss = sum(w[i] * s[i][c] for i in range(len(w)))
        a = max(kk / ss, 1e-12)
        rgb.append(1 / (1 + a + math.sqrt(a * a + 2 * a)))
    return lab_of_linear(rgb)


def main():
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("template")
    p.add_argument("start", help="materials file with a 'reflectance' for every material")
    p.add_argument("out")
    p.add_argument("--sigma", type=float, default=0.3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--test-count", type=int, default=40)
    a = p.parse_args()
    rng = random.Random(a.seed)
    start = json.load(open(a.start))
    names = [m["name"] for m in start["materials"]]
    r = [[min(max(v * math.exp(rng.uniform(-0.3, 0.3)), 0.01), 0.95) for v in m["reflectance"]]
         for m in start["materials"]]
    s = [[math.exp(rng.uniform(math.log(0.2), math.log(5.0))) for _ in range(3)] for _ in names]
    k = [[s[i][c] * (1 - r[i][c]) ** 2 / (2 * r[i][c]) for c in range(3)] for i in range(len(names))]
    os.makedirs(a.out, exist_ok=True)
    truth = {"name": "synthetic truth", "description": "The known two-constant model "
             f"synthetic-swatches.py drew (seed {a.seed}); not a real filament set.",
             "materials": [{"name": n, "reflectance": r[i], "scattering": s[i]}
                           for i, n in enumerate(names)]}
    json.dump(truth, open(os.path.join(a.out, "truth.json"), "w"), indent=2)

    with open(a.template, newline="") as f:
        rows = [row for row in csv.reader(f) if row]
    header, columns = rows[0], rows[0][3:]
    index = [names.index(c) for c in columns]

    def write(path, mixtures):
        with open(path, "w", newline="") as f:
            out = csv.writer(f, lineterminator="\n")
            out.writerow(header)
            for w_cols in mixtures:
                w = [0.0] * len(names)
                for j, i in enumerate(index):
                    w[i] = w_cols[j]
                lab = [v + rng.gauss(0, a.sigma) for v in mixture_lab(w, k, s)]
                out.writerow([f"{v:.2f}" for v in lab] + [f"{v:.6g}" for v in w_cols])

    write(os.path.join(a.out, "SWATCHES.csv"), [[float(v) for v in row[3:]] for row in rows[1:]])
    tests = []
    for _ in range(a.test_count):
        w = [0.0] * len(columns)
        for _ in range(rng.randint(1, 3)):
            w[rng.randrange(len(columns))] += rng.expovariate(1.0)
        tests.append([v / sum(w) for v in w])
    write(os.path.join(a.out, "test.csv"), tests)


if __name__ == "__main__":
    main()

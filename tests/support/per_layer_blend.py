#!/usr/bin/env python3
"""A per-layer mixing post-processor of the kind slicers ship for mixing hotends.

Like Cura's ColorMix script (a linear blend of two filaments from a start layer to an end layer,
written as M163/M164) and the gradient scripts for PrusaSlicer and Marlin, it writes one mix per
layer change and knows nothing of the chamber's lag: at each layer marker (PrusaSlicer
";LAYER_CHANGE", OrcaSlicer "; CHANGE_LAYER", Cura ";LAYER:n") it inserts

    M163 S0 P<w0>
    ...
    M163 S<n-1> P<wn-1>
    M164 S<tool>

with the mix of that layer: the stops spread evenly from the first layer to the last, linear in
the mix fractions between neighbouring stops (a stop per layer gives each layer its own). The
tests of `fusedep score` run it on sliced objects; `make score-demo` on the demo vase.

    per_layer_blend.py IN.gcode OUT.gcode --stops "0,0,1,0,0;1,0,0,0,0" [--tool 0] [--decimals 4]
    per_layer_blend.py IN.gcode OUT.gcode --stops-csv feedrates.csv   (fusedep print's: a stop a row)
"""
import argparse
import sys

MARKERS = (";LAYER_CHANGE", "; CHANGE_LAYER", ";LAYER:")


def parse_stops(text):
    stops = []
    for stop in text.split(";"):
        weights = [float(w) for w in stop.split(",")]
        total = sum(weights)
        if total <= 0 or min(weights) < 0:
            sys.exit(f"per_layer_blend: stop '{stop}' is not a mix")
        stops.append([w / total for w in weights])
    if len({len(s) for s in stops}) != 1:
        sys.exit("per_layer_blend: the stops have different numbers of channels")
    return stops


def stops_from_csv(path):
    with open(path) as f:
        rows = [line.strip().split(",") for line in f if line.strip()]
    return ";".join(",".join(r[3:]) for r in rows[1:])  # step,row,col, then one per material


def layer_mix(stops, layer, layers):
    if len(stops) == 1 or layers == 1:
        return stops[0]
    p = layer / (layers - 1) * (len(stops) - 1)
    j = min(int(p), len(stops) - 2)
    f = p - j
    return [(1 - f) * a + f * b for a, b in zip(stops[j], stops[j + 1])]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("input")
    ap.add_argument("output")
    ap.add_argument("--stops", help="mixes separated by ';', weights by ','")
    ap.add_argument("--stops-csv", help="a feedrates.csv of fusedep print: its rows are the stops")
    ap.add_argument("--tool", type=int, default=0, help="the virtual tool M164 commits to")
    ap.add_argument("--decimals", type=int, default=4)
    a = ap.parse_args()
    if bool(a.stops) == bool(a.stops_csv):
        sys.exit("per_layer_blend: give --stops or --stops-csv")
    stops = parse_stops(a.stops or stops_from_csv(a.stops_csv))
    with open(a.input) as f:
        lines = f.read().split("\n")
    layers = sum(1 for line in lines if line.startswith(MARKERS))
    if layers == 0:
        sys.exit("per_layer_blend: no layer markers")
    out, layer = [], 0
    for line in lines:
        out.append(line)
        if line.startswith(MARKERS):
            mix = layer_mix(stops, layer, layers)
            out += [f"M163 S{k} P{w:.{a.decimals}f}" for k, w in enumerate(mix)]
            out.append(f"M164 S{a.tool}")
            layer += 1
    with open(a.output, "w") as f:
        f.write("\n".join(out))


if __name__ == "__main__":
    main()

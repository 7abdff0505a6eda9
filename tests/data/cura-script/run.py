#!/usr/bin/env python3
"""Runs scripts/cura/FusedepPaint.py as Cura's post-processing plugin would, outside Cura.
Usage: run.py FUSEDEP IN.gcode OUT.gcode COLOUR [CONFIG]
The G-code is handed to the script cut into pieces as Cura does (before every ";LAYER:" line);
the pieces it returns are joined into OUT.gcode; prints how many pieces came back and whether
each after the first starts a layer."""
import os
import sys

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, here)  # the stand-in Script module
sys.path.insert(0, os.path.join(here, "..", "..", "..", "scripts", "cura"))
import FusedepPaint  # noqa: E402

program, source, out, colour = sys.argv[1:5]
script = FusedepPaint.FusedepPaint()
script.values = {"program": program, "colour": colour,
                 "config": sys.argv[5] if len(sys.argv) > 5 else ""}
with open(source, newline="") as f:
    data = FusedepPaint.split_layers(f.read())
pieces = script.execute(data)
with open(out, "w", newline="") as f:
    f.write("".join(pieces))
layers = all(p.startswith(";LAYER:") for p in pieces[1:])
print("pieces %d in %d layers %s" % (len(pieces), len(data), "yes" if layers else "no"))

#!/usr/bin/env python3
"""Writes the meshes of fusedep paint's tests and demo (ASCII STL, mm): a box, a cylinder and a
vase (a cylinder whose radius swells with height), a mushroom (a thin stem under a wide cap: the
cap overhangs, so it slices with supports), and the larger demo vase.
Usage: make-paint-meshes.py OUT_DIR"""
import math
import os
import sys


def facet(out, a, b, c):
    out.append("facet normal 0 0 0\n outer loop\n")
    for p in (a, b, c):
        out.append(" vertex %.6f %.6f %.6f\n" % p)
    out.append(" endloop\nendfacet\n")


def box(sx, sy, sz):
    v = [(x, y, z) for x in (0, sx) for y in (0, sy) for z in (0, sz)]
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    out = []
    for q in quads:
        a, b, c, d = (v[i] for i in q)
        facet(out, a, b, c)
        facet(out, a, c, d)
    return out


def revolved(radius_at, height, rings, segments):
    """A closed solid of revolution around z through (0, 0): radius_at(z) for z in [0, height]."""
    out = []
    zs = [height * i / rings for i in range(rings + 1)]
    ring = [[(radius_at(z) * math.cos(2 * math.pi * k / segments),
              radius_at(z) * math.sin(2 * math.pi * k / segments), z) for k in range(segments)]
            for z in zs]
    for i in range(rings):
        for k in range(segments):
            a, b = ring[i][k], ring[i][(k + 1) % segments]
            c, d = ring[i + 1][(k + 1) % segments], ring[i + 1][k]
            facet(out, a, b, c)
            facet(out, a, c, d)
    for z, r, up in ((0.0, ring[0], False), (height, ring[-1], True)):
        centre = (0.0, 0.0, z)
        for k in range(segments):
            a, b = r[k], r[(k + 1) % segments]
            facet(out, centre, a, b) if up else facet(out, centre, b, a)
    return out


def write(path, name, facets):
    with open(path, "w") as f:
        f.write("solid %s\n" % name)
        f.writelines(facets)
        f.write("endsolid %s\n" % name)


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else "."
    os.makedirs(out, exist_ok=True)
    write(os.path.join(out, "box.stl"), "box", box(12, 12, 4))
    write(os.path.join(out, "cylinder.stl"), "cylinder",
          revolved(lambda z: 7.0, 4.0, 1, 48))
    write(os.path.join(out, "vase.stl"), "vase",
          revolved(lambda z: 6.0 + 2.0 * math.sin(math.pi * z / 8.0), 8.0, 16, 48))
    write(os.path.join(out, "mushroom.stl"), "mushroom",
          revolved(lambda z: 3.0 if z < 2.9 else 7.0, 4.0, 8, 48))
    write(os.path.join(out, "demo-vase.stl"), "demo_vase",
          revolved(lambda z: 11.0 + 3.0 * math.sin(math.pi * z / 20.0), 30.0, 10, 48))


if __name__ == "__main__":
    main()

#!/usr/bin/env python3
"""Writes the textured mesh of fusedep paint's tests: a closed cylinder (radius 10 mm, 12 mm tall,
24 segments, 3 rings) whose side carries a texture wrapped once around it (material "side", map_Kd
stripes.png, 8 x 4 px: four vertical bands, red, yellow, blue, green) and whose caps have a plain
Kd colour (material "cap"). Files: textured-cylinder.obj, textured-cylinder.mtl, stripes.png.
Usage: make-textured-mesh.py OUT_DIR"""
import math
import os
import struct
import sys
import zlib

RADIUS, HEIGHT, SEGMENTS, RINGS = 10.0, 12.0, 24, 3
BANDS = [(230, 30, 30), (240, 210, 40), (30, 60, 230), (30, 170, 70)]


def png(width, height, rgb_at):
    rows = b"".join(b"\x00" + bytes(c for x in range(width) for c in rgb_at(x, y))
                    for y in range(height))

    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data +
                struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(rows, 9)) + chunk(b"IEND", b""))


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    v, vt, faces = [], [], []
    # Side: (SEGMENTS + 1) columns (the seam repeated so u runs 0..1) x (RINGS + 1) rows.
    for i in range(RINGS + 1):
        z = HEIGHT * i / RINGS
        for k in range(SEGMENTS + 1):
            a = 2 * math.pi * k / SEGMENTS
            v.append((RADIUS * math.cos(a), RADIUS * math.sin(a), z))
            vt.append((k / SEGMENTS, z / HEIGHT))
    col = SEGMENTS + 1
    side = []
    for i in range(RINGS):
        for k in range(SEGMENTS):
            a, b = i * col + k, i * col + k + 1
            c, d = (i + 1) * col + k + 1, (i + 1) * col + k
            side += [(a, b, c), (a, c, d)]
    # Caps: a centre vertex each, fans to the rings (no UVs: the cap material has no texture).
    bottom, top = len(v), len(v) + 1
    v += [(0.0, 0.0, 0.0), (0.0, 0.0, HEIGHT)]
    caps = []
    for k in range(SEGMENTS):
        caps.append((bottom, k + 1, k))
        caps.append((top, RINGS * col + k, RINGS * col + k + 1))
    obj = ["# fusedep paint test mesh (scripts/make-textured-mesh.py), mm\n",
           "mtllib textured-cylinder.mtl\n"]
    obj += ["v %.6f %.6f %.6f\n" % p for p in v]
    obj += ["vt %.6f %.6f\n" % t for t in vt]
    obj.append("usemtl side\n")
    obj += ["f %d/%d %d/%d %d/%d\n" % (a + 1, a + 1, b + 1, b + 1, c + 1, c + 1) for a, b, c in side]
    obj.append("usemtl cap\n")
    obj += ["f %d %d %d\n" % (a + 1, b + 1, c + 1) for a, b, c in caps]
    with open(os.path.join(out_dir, "textured-cylinder.obj"), "w") as f:
        f.writelines(obj)
    with open(os.path.join(out_dir, "textured-cylinder.mtl"), "w") as f:
        f.write("newmtl side\nKd 1 1 1\nmap_Kd stripes.png\n\nnewmtl cap\nKd 0.5 0.25 0.125\n")
    with open(os.path.join(out_dir, "stripes.png"), "wb") as f:
        f.write(png(8, 4, lambda x, y: BANDS[x // 2]))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "tests/data/paint")

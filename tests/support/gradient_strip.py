#!/usr/bin/env python3
"""Samples a colour gradient as fusedep's gradient source makes it, into a one-row image.

    gradient_strip.py '#e02020,#f0d020,#2040e0' N OUT.ppm

Pixel i is the gradient at t = i / (N - 1): the colours spread evenly over [0, 1], linear in
linear light between neighbours (sRGB decoded and encoded per IEC 61966-2-1), rounded to 8 bits.
`fusedep print OUT.ppm --controller naive` then gives each pixel's inverse mixture in its
feedrates.csv: the stops of a per-layer script that knows each layer's colour (`make score-demo`).
"""
import sys


def to_linear(c):
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def to_srgb(c):
    return 12.92 * c if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055


def main():
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    colors = []
    for hexcolor in sys.argv[1].split(","):
        h = hexcolor.lstrip("#")
        colors.append([to_linear(int(h[k:k + 2], 16) / 255) for k in (0, 2, 4)])
    n = int(sys.argv[2])
    pixels = bytearray()
    for i in range(n):
        s = (i / (n - 1) if n > 1 else 0) * (len(colors) - 1)
        k = min(int(s), len(colors) - 2)
        f = s - k
        for ch in range(3):
            v = (1 - f) * colors[k][ch] + f * colors[k + 1][ch]
            pixels.append(round(min(max(to_srgb(v), 0), 1) * 255))
    with open(sys.argv[3], "wb") as out:
        out.write(b"P6\n%d 1\n255\n" % n + bytes(pixels))


if __name__ == "__main__":
    main()

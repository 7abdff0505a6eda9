#!/usr/bin/python3
"""Degrades a rendered scan of the nozzle test plate like a careless photo: rotation, scale,
blur, a colour cast and noise (for docs/calibrate-nozzle.md's example; the tests do the same
with OpenCV in C++)."""
import argparse

import numpy as np
from skimage import io, transform, filters


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("scan")
    ap.add_argument("-o", "--output", required=True)
    ap.add_argument("--rotate", type=float, default=-3.0, help="degrees")
    ap.add_argument("--scale", type=float, default=0.85)
    ap.add_argument("--blur", type=float, default=1.0, help="Gaussian sigma, px")
    ap.add_argument("--noise", type=float, default=6.0, help="Gaussian sigma, 8-bit units")
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    img = io.imread(a.scan)[..., :3].astype(np.float64) / 255
    img = transform.rotate(img, a.rotate, resize=True, mode="constant", cval=0.47)
    img = transform.rescale(img, a.scale, channel_axis=2, anti_aliasing=True)
    img = filters.gaussian(img, sigma=a.blur, channel_axis=2)
    img = img * np.array([0.92, 0.85, 1.0]) + np.array([0.04, 0.015, 0.0])  # a warm cast
    img += np.random.default_rng(a.seed).normal(0, a.noise / 255, img.shape)
    io.imsave(a.output, (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8), check_contrast=False)


if __name__ == "__main__":
    main()

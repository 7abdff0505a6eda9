#!/usr/bin/env python3
"""Generates the image-quality fixtures: small RGB PNG pairs and skimage's PSNR and SSIM on them.

Writes tests/data/metrics/*.png and tests/data/metrics/expected.json. scikit-image is the oracle
for tests/metrics_test.cpp: PSNR with data_range=1 and SSIM as Wang et al. 2004 (Gaussian
weights, sigma 1.5, population covariance), both on the 8-bit images divided by 255 (float64).
Deterministic (fixed seed); needs python3 with numpy and scikit-image (Debian: python3-numpy,
python3-skimage). Run from anywhere:  python3 scripts/make-metrics-fixtures.py
"""

import json
import struct
import zlib
from pathlib import Path

import numpy as np
import skimage
from skimage.filters import gaussian
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

SEED = 20040401  # any fixed value; the fixtures only need to be reproducible
OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "metrics"


def write_png(path, rgb):
    """Writes an 8-bit RGB array (height, width, 3) as a PNG (no dependency beyond zlib)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))  # filter type 0 per row

    def chunk(tag, data):
        body = tag + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8-bit truecolour
    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(raw, 9)) +
           chunk(b"IEND", b""))
    path.write_bytes(png)


def to_u8(img):
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def smooth(w, h, phase):
    """A smooth colour pattern in [0, 1]: gradients and low-frequency sinusoids per channel."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    r = 0.5 + 0.4 * np.sin(2 * np.pi * x / w + phase) * np.cos(np.pi * y / h)
    g = 0.15 + 0.7 * (x + y) / (w + h - 2)
    b = 0.5 + 0.35 * np.cos(2 * np.pi * (x * 0.7 + y * 1.3) / max(w, h) + 2 * phase)
    return np.stack([r, g, b], axis=-1)


def textured(w, h, rng):
    """A busier pattern: checkerboard blocks over a gradient, with fine noise."""
    y, x = np.mgrid[0:h, 0:w]
    checker = ((x // 4 + y // 3) % 2).astype(np.float64)
    base = np.stack([0.2 + 0.6 * checker, 0.3 + 0.4 * x / (w - 1), 0.8 - 0.5 * checker], -1)
    return np.clip(base + rng.normal(0.0, 0.03, base.shape), 0, 1)


def noisy(img, rng, sigma):
    return np.clip(img + rng.normal(0.0, sigma, img.shape), 0, 1)


def blurred_shifted(img, dy, dx):
    blurred = gaussian(img, sigma=1.0, channel_axis=-1, mode="nearest", preserve_range=True)
    return np.roll(blurred, shift=(dy, dx), axis=(0, 1))


def main():
    rng = np.random.default_rng(SEED)
    OUT.mkdir(parents=True, exist_ok=True)
    images = {}
    for w, h, phase in [(32, 24, 0.3), (40, 40, 1.1), (11, 17, 2.0)]:
        tag = f"{w}x{h}"
        s = smooth(w, h, phase)
        images[f"smooth_{tag}"] = to_u8(s)
        images[f"noisy_{tag}"] = to_u8(noisy(s, rng, 0.05))
        images[f"blurred_{tag}"] = to_u8(blurred_shifted(s, 1, 2))
    images["textured_40x40"] = to_u8(textured(40, 40, rng))
    images["textured_noisy_40x40"] = to_u8(noisy(images["textured_40x40"] / 255.0, rng, 0.15))
    images["textured_blurred_40x40"] = to_u8(blurred_shifted(images["textured_40x40"] / 255.0,
                                                            -2, 1))
    for name, rgb in images.items():
        write_png(OUT / f"{name}.png", rgb)

    pairs = []
    for tag in ["32x24", "40x40", "11x17"]:
        pairs += [(f"smooth_{tag}", f"noisy_{tag}"), (f"smooth_{tag}", f"blurred_{tag}"),
                  (f"noisy_{tag}", f"blurred_{tag}")]
    pairs += [("textured_40x40", "textured_noisy_40x40"),
              ("textured_40x40", "textured_blurred_40x40"),
              ("smooth_40x40", "textured_40x40")]

    entries = []
    for a_name, b_name in pairs:
        a = images[a_name].astype(np.float64) / 255.0
        b = images[b_name].astype(np.float64) / 255.0
        psnr = peak_signal_noise_ratio(a, b, data_range=1.0)
        ssim = structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
                                     use_sample_covariance=False, data_range=1.0, channel_axis=-1)
        entries.append({"a": f"{a_name}.png", "b": f"{b_name}.png", "width": int(a.shape[1]),
                        "height": int(a.shape[0]), "psnr": float(psnr), "ssim": float(ssim)})

    expected = {
        "generator": "scripts/make-metrics-fixtures.py",
        "oracle": f"scikit-image {skimage.__version__}, numpy {np.__version__}",
        "inputs": "8-bit PNG values / 255 as float64, interleaved RGB",
        "psnr": "peak_signal_noise_ratio(a, b, data_range=1)",
        "ssim": ("structural_similarity(a, b, gaussian_weights=True, sigma=1.5, "
                 "use_sample_covariance=False, data_range=1, channel_axis=-1)"),
        "pairs": entries,
    }
    with open(OUT / "expected.json", "w") as f:
        json.dump(expected, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()

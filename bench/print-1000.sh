#!/usr/bin/env bash
# End-to-end timing and peak memory of `fusedep print` on a 1000 x 1000 image, per controller.
# Usage: bench/print-1000.sh [BUILD_DIR] [CONTROLLERS...]   (default: build naive delay)
# The gamut table is built (and cached) by a first untimed run.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
shift || true
controllers=("${@:-naive delay}")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$build/fusedep" gamut data/samples/astronaut.png --width 1000 -o "$work/astronaut-1000.png" >/dev/null
for c in ${controllers[@]}; do
  /usr/bin/time -f "$c: %e s wall, %M KiB peak" "$build/fusedep" print "$work/astronaut-1000.png" \
    --controller "$c" --printer bench/printer-unbounded.json -o "$work/$c" 2>&1 >/dev/null |
    grep -E " s wall"
  grep -E '"(psnr|ssim|plan_seconds|seconds)"' "$work/$c/metrics.json" | tr -d ' \n'; echo
done

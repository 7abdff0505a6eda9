#!/usr/bin/env bash
# The learned policy against delay and optimal (docs/learning.md, "Evaluation"):
#   scripts/eval-learned.sh [BUILD_DIR] [OUT_DIR]      (make eval-learned; default build, out/eval-learned)
# 1. data/eval (scripts/fetch-eval-images.sh) and 20 held-out procedural images
#    (bench_learn_procedural), each at 64, 256 and 512 px, with the paper's nozzle (xi 0.6, n 5);
# 2. the nozzle grid: xi in {0.3, 0.6, 0.9} x n in {2, 5, 8} on data/eval at GRID_WIDTH px
#    (default 128).
# Writes OUT_DIR/summary.md (scripts/planner-table.py: means and per-image counts of images where
# learned and optimal are at least as good as delay) beside each run's eval folder.
# POLICY=FILE evaluates another policy file (default: the shipped one).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
out=${2:-out/eval-learned}
grid_width=${GRID_WIDTH:-128}
policy=(${POLICY:+--policy "$POLICY"})
mkdir -p "$out"
bash scripts/fetch-eval-images.sh data/eval
"$build/bench_learn_procedural" "$out/procedural-images" --count 20 --size 512
runs=()
for set in eval procedural; do
  images=data/eval
  [ "$set" = procedural ] && images="$out/procedural-images"
  for width in 64 256 512; do
    dir="$out/$set-$width"
    echo "== $set images at $width px"
    "$build/fusedep" eval --images "$images" --controllers learned,delay,optimal --width "$width" \
      -o "$dir" "${policy[@]}" >/dev/null
    runs+=("$set $width px=$dir/results.json")
  done
done
grid=()
for xi in 0.3 0.6 0.9; do
  for n in 2 5 8; do
    dir="$out/grid-xi$xi-n$n"
    echo "== nozzle xi $xi, n $n at $grid_width px"
    "$build/fusedep" eval --images data/eval --controllers learned,delay,optimal \
      --width "$grid_width" --xi "$xi" --delay "$n" -o "$dir" "${policy[@]}" >/dev/null
    grid+=("xi $xi n $n=$dir/results.json")
  done
done
{
  echo "# Learned, delay and optimal (load average at the start: $(cut -d' ' -f1-3 /proc/loadavg))"
  echo
  echo "## Image sets and sizes (xi 0.6, n 5)"
  echo
  python3 scripts/planner-table.py "${runs[@]}"
  echo
  echo "## Nozzle grid (data/eval at $grid_width px)"
  echo
  python3 scripts/planner-table.py "${grid[@]}"
} >"$out/summary.md.tmp"
mv "$out/summary.md.tmp" "$out/summary.md"
echo "eval-learned: $out/summary.md"

#!/usr/bin/env bash
# End-to-end timing and peak memory of `fusedep print` on a 1000 x 1000 image, per controller.
# Usage: bench/print-1000.sh [BUILD_DIR] [CONTROLLERS...]   (default: build naive delay)
# RUNS=N repeats each controller N times (default 1) and prints the median wall and CPU time.
# Per run: wall, user and system CPU seconds, peak memory (/usr/bin/time), the load average,
# and the stage seconds that metrics.json records. The gamut table is built (and cached) by a
# first untimed run.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
shift || true
controllers=("${@:-naive delay}")
runs=${RUNS:-1}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$build/fusedep" gamut data/samples/astronaut.png --width 1000 -o "$work/astronaut-1000.png" >/dev/null
median() { sort -g | awk '{v[NR] = $1} END {print (NR % 2) ? v[(NR + 1) / 2] : (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
for c in ${controllers[@]}; do
  : >"$work/times"
  for ((i = 1; i <= runs; i++)); do
    load=$(cut -d' ' -f1 /proc/loadavg)
    /usr/bin/time -o "$work/time" -f "%e %U %S %M" "$build/fusedep" print "$work/astronaut-1000.png" \
      --controller "$c" --printer bench/printer-unbounded.json -o "$work/$c" >/dev/null 2>&1
    read -r wall user sys peak <"$work/time"
    cpu=$(echo "$user + $sys" | bc)
    echo "$wall $cpu" >>"$work/times"
    echo "$c: ${wall} s wall, ${user} s user + ${sys} s sys = ${cpu} s CPU, $((peak / 1024)) MiB peak (load ${load})"
    python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print('  stages:', ', '.join(f'{k} {v:.3f}' for k, v in d['stage_seconds'].items()), '| psnr', round(d['psnr'], 3))" "$work/$c/metrics.json"
  done
  if ((runs > 1)); then
    echo "$c: median of $runs: $(cut -d' ' -f1 "$work/times" | median) s wall, $(cut -d' ' -f2 "$work/times" | median) s CPU"
  fi
done

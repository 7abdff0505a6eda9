#!/usr/bin/env bash
# Runs the same fusedep commands with two binaries and reports every output file that differs.
#
#   bench/compare-outputs.sh OLD_BINARY NEW_BINARY [WORK_DIR]
#
# Meant for refactorings that must not change results: build the previous commit's binary (e.g.
# in a second worktree), build the new one, and run this from the repository root. Covered:
# `print` with every controller on the three bundled samples at 64 and 256 px, `eval`, `simulate`
# of a printed feedrates.csv, `gamut`, and `train --stop-after` on a tiny configuration (three
# imitation rounds and one PPO iteration). Both binaries read the same files by relative paths
# (materials, printer, policy) and write into the same folder (then moved aside), so paths
# recorded in outputs agree; each starts from an empty gamut cache, so nothing one run writes is
# read by the other.
#
# Compared byte for byte, except for wall-clock timings, removed first: in JSON files the keys
# ending in "seconds"; in CSV files the columns whose header ends in "seconds"; in Markdown and
# HTML tables the "Time (s)" column; in training checkpoints (learn/container.h) the JSON part's
# "elapsed" and the wall-clock column of its curve rows, and the checksum that covers them.
# A checkpoint's LibTorch archive is compared as the sorted list of its tensors' bytes: LibTorch
# keys the optimiser's state by memory address, so the order it stores them in varies from one
# run of the same binary to the next.
# Exit status 0 when everything matches, 1 when a file differs or exists on one side only, 2 on
# a usage error or a command that failed.
set -euo pipefail

if [[ $# -lt 2 || $# -gt 3 ]]; then
  echo "usage: $0 OLD_BINARY NEW_BINARY [WORK_DIR]" >&2
  exit 2
fi
old_bin=$(realpath "$1")
new_bin=$(realpath "$2")
work=${3:-$(mktemp -d -t fusedep-compare.XXXXXX)}
for b in "$old_bin" "$new_bin"; do
  [[ -x "$b" ]] || { echo "$0: not an executable: $b" >&2; exit 2; }
done
[[ -f data/samples/astronaut.png ]] || { echo "$0: run from the repository root" >&2; exit 2; }
mkdir -p "$work"

controllers=${COMPARE_CONTROLLERS:-naive delay optimal learned sublayer sublayer-superposed}
widths=${COMPARE_WIDTHS:-64 256}
samples=(data/samples/astronaut.png data/samples/chelsea.png data/samples/coffee.png)
common=(--materials data/materials/cmykw-pla.json --threads 2)
printer=(--printer data/printers/mixing-5.json)

cat >"$work/tiny-train.json" <<'EOF'
{
  "procedural_images": 3, "procedural_size": 24, "crop": 16,
  "validation_crops": 2, "validation_crop": 16, "validate_every": 1,
  "window": 5, "window_offset": 5, "channels": [8, 8, 8], "hidden": 32,
  "observe_inverse": true, "action": "residual_log", "mean_command": false,
  "envs": 2, "rollout_steps": 32, "total_steps": 128, "epochs": 1, "minibatches": 2,
  "imitation_rounds": 3, "imitation_crops": 4, "imitation_epochs": 2,
  "imitation_batch": 64, "expert_horizon": 5, "expert_iterations": 5,
  "checkpoint_every": 1, "threads": 2
}
EOF

run_side() {
  local side=$1 bin=$2 out="$work/run"
  local cache=(--cache-dir "$work/run-cache")
  rm -rf "$out" "$work/run-cache" "$work/$side"
  mkdir -p "$out"
  local log="$work/$side.log"
  : >"$log"
  step() {
    echo "+ $*" >>"$log"
    if ! "$@" >>"$log" 2>&1; then
      echo "$0: failed with $side binary: $*" >&2
      tail -5 "$log" >&2
      exit 2
    fi
  }
  for img in "${samples[@]}"; do
    local name
    name=$(basename "$img" .png)
    for w in $widths; do
      for c in $controllers; do
        local extra=()
        [[ $c == learned ]] && extra=(--policy models/default-policy.pt)
        step "$bin" print "$img" --width "$w" --controller "$c" -o "$out/print/$name-$w-$c" \
          "${common[@]}" "${printer[@]}" "${cache[@]}" "${extra[@]}"
      done
    done
    step "$bin" gamut "$img" --width 64 -o "$out/gamut/$name.png" "${common[@]}" "${cache[@]}"
  done
  step "$bin" simulate "$out/print/chelsea-64-delay/feedrates.csv" -o "$out/simulate/chelsea.png" \
    "${common[@]}" "${printer[@]}" "${cache[@]}"
  mkdir -p "$out/eval-images"
  cp data/samples/chelsea.png data/samples/coffee.png "$out/eval-images/"
  local eval_controllers
  eval_controllers=$(echo "$controllers" | tr ' ' ',')
  step "$bin" eval --images "$out/eval-images" --controllers "$eval_controllers" --width 48 \
    -o "$out/eval" --policy models/default-policy.pt "${common[@]}" "${printer[@]}" "${cache[@]}"
  step "$bin" train --config "$work/tiny-train.json" -o "$out/train" --stop-after 4
  rm -rf "$out/eval-images" "$work/run-cache"
  mv "$out" "$work/$side"
}

echo "old: $old_bin"
echo "new: $new_bin"
echo "work folder: $work"
run_side old "$old_bin"
run_side new "$new_bin"

python3 - "$work/old" "$work/new" <<'EOF'
import csv, io, json, os, re, struct, sys, zipfile

old_root, new_root = sys.argv[1], sys.argv[2]

def files(root):
    found = set()
    for folder, _, names in os.walk(root):
        for name in names:
            rel = os.path.relpath(os.path.join(folder, name), root)
            found.add(rel)
    return found

def drop_seconds(value):
    if isinstance(value, dict):
        return {k: drop_seconds(v) for k, v in value.items() if not k.endswith("seconds")}
    if isinstance(value, list):
        return [drop_seconds(v) for v in value]
    return value

def without_time_column(text):
    # Markdown rows "| a | b |" and HTML rows "<tr><td>..</td></tr>": drop the cell under the
    # header "Time (s)" of each table.
    out, column = [], None
    for line in text.split("\n"):
        cells = re.findall(r"<t[hd][^>]*>.*?</t[hd]>", line)
        if cells:
            names = [re.sub(r"<[^>]+>", "", c) for c in cells]
            if "Time (s)" in names:
                column = names.index("Time (s)")
            if column is not None and column < len(cells):
                line = line.replace(cells[column], "", 1)
        elif line.startswith("|"):
            parts = line.split("|")
            names = [p.strip() for p in parts]
            if "Time (s)" in names:
                column = names.index("Time (s)")
            if column is not None and column < len(parts):
                del parts[column]
                line = "|".join(parts)
        elif "</table>" in line or not line.strip():
            column = None
        out.append(line)
    return "\n".join(out)

def seconds_columns(folder, width):
    # The curve rows a checkpoint carries are the rows of a CSV beside it: the columns its
    # header names "...seconds" are wall-clock times.
    for name in sorted(os.listdir(folder)):
        if name.endswith(".csv"):
            with open(os.path.join(folder, name), newline="") as f:
                header = next(csv.reader(f), [])
            if len(header) == width:
                return {i for i, h in enumerate(header) if h.endswith("seconds")}
    return set()

def checkpoint_parts(path, data):
    if not data.startswith(b"FUSEDEP-"):
        return data
    pos, parts = 20, [data[:20]]
    while pos + 8 <= len(data) - 8:
        (n,) = struct.unpack("<Q", data[pos:pos + 8])
        part = data[pos + 8:pos + 8 + n]
        pos += 8 + n
        if part.startswith(b"PK"):
            archive = zipfile.ZipFile(io.BytesIO(part))
            tensors = sorted(archive.read(n) for n in archive.namelist()
                             if re.search(r"/data/[0-9]+$", n))
            parts.append(b"\0".join(tensors))
            continue
        try:
            meta = json.loads(part)
        except ValueError:
            parts.append(part)
            continue
        if isinstance(meta, dict):
            meta.pop("elapsed", None)
            rows = meta.get("rows")
            if isinstance(rows, list) and rows and isinstance(rows[0], list):
                drop = seconds_columns(os.path.dirname(path), len(rows[0]))
                meta["rows"] = [[v for i, v in enumerate(r) if i not in drop] for r in rows]
            meta = drop_seconds(meta)
        parts.append(json.dumps(meta, sort_keys=True).encode())
    return b"\0".join(parts)

def normalised(path):
    data = open(path, "rb").read()
    if path.endswith(".bin"):
        return checkpoint_parts(path, data)
    if path.endswith(".md") or path.endswith(".html"):
        return without_time_column(data.decode("utf-8", "replace")).encode()
    if path.endswith(".json"):
        try:
            return json.dumps(drop_seconds(json.loads(data)), sort_keys=True).encode()
        except ValueError:
            return data
    if path.endswith(".csv"):
        rows = list(csv.reader(io.StringIO(data.decode("utf-8", "replace"))))
        if rows:
            keep = [i for i, h in enumerate(rows[0]) if not h.endswith("seconds")]
            return "\n".join(",".join(r[i] for i in keep if i < len(r)) for r in rows).encode()
    return data

old, new = files(old_root), files(new_root)
bad = 0
for rel in sorted(old | new):
    if rel not in new:
        print(f"only in old: {rel}"); bad += 1
    elif rel not in old:
        print(f"only in new: {rel}"); bad += 1
    elif normalised(os.path.join(old_root, rel)) != normalised(os.path.join(new_root, rel)):
        print(f"differs: {rel}"); bad += 1
print(f"{len(old | new)} files compared, {bad} differ")
sys.exit(1 if bad else 0)
EOF

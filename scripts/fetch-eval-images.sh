#!/usr/bin/env bash
# Builds the evaluation image set, or the training photographs: colour images from Debian
# packages, cropped square.
#
#   scripts/fetch-eval-images.sh [OUT_DIR]     (default data/eval; EVAL_IMAGE_SIZE=512 px)
#   IMAGE_SET=train scripts/fetch-eval-images.sh [OUT_DIR]   (default data/train)
#
# The evaluation set (20 images; none of them is one of the bundled samples astronaut, coffee and
# chelsea):
#   - scikit-image's data images (python3-skimage, installed by scripts/install-deps.sh):
#     6 colour images: photographs, a micrograph, a fundus photograph, a colour wheel, a logo;
#   - photographs from two desktop wallpaper packages, mate-backgrounds (8) and
#     plasma-workspace-wallpapers (6).
# The training set (IMAGE_SET=train, the `image_folders` of configs/default.json): other
# wallpapers of the same two packages (21: photographs, paintings and rendered abstracts; the
# packages' transparent overlays are left out), none of them in the evaluation set or the samples.
# Where a package is not installed, its .deb is fetched with `apt-get download` into a scratch
# folder and unpacked there with `dpkg-deb -x`: nothing is installed on the system.
# Each image is centre-cropped to a square, resized to EVAL_IMAGE_SIZE px (Lanczos) and written
# as PNG (alpha composited over white). OUT_DIR/LICENSES.md records each image's source, author
# and licence, as the packages state them. The sets are generated, not committed (data/eval/ and
# data/train/ are in .gitignore); the script does nothing when OUT_DIR already holds the
# complete set.
set -euo pipefail

set_name=${IMAGE_SET:-eval}
case "$set_name" in
  eval) out=${1:-data/eval} ;;
  train) out=${1:-data/train} ;;
  *)
    echo "fetch-eval-images: IMAGE_SET must be eval or train, got '$set_name'" >&2
    exit 1
    ;;
esac
size=${EVAL_IMAGE_SIZE:-512}
python=/usr/bin/python3
skimage_dir=/usr/lib/python3/dist-packages/skimage/data

# name|package|path inside the package (a glob; the largest match is used)|subject|author|licence
eval_images=(
  "rocket|python3-skimage|$skimage_dir/rocket.jpg|DSCOVR launch on a Falcon 9 at night|SpaceX|public domain (released by SpaceX)"
  "hubble-deep-field|python3-skimage|$skimage_dir/hubble_deep_field.jpg|Hubble eXtreme Deep Field, galaxies|NASA|public domain (NASA imagery)"
  "immunohistochemistry|python3-skimage|$skimage_dir/ihc.png|colonic glands, IHC-stained micrograph|Center for Microscopy And Molecular Imaging (CMMI)|no known copyright restrictions"
  "retina|python3-skimage|$skimage_dir/retina.jpg|fundus photograph of a human retina|Mikael Häggström (Wikimedia Commons)|CC0 1.0"
  "colorwheel|python3-skimage|$skimage_dir/color.png|synthetic colour wheel (smooth hue and value ramps)|scikit-image developers|BSD-3-Clause (scikit-image)"
  "skimage-logo|python3-skimage|$skimage_dir/logo.png|flat-colour logo with sharp edges|scikit-image developers|BSD-3-Clause (scikit-image)"
  "aqua|mate-backgrounds|/usr/share/backgrounds/mate/nature/Aqua.jpg|water drop splash|Charles Barbin|GPL-2+"
  "dune|mate-backgrounds|/usr/share/backgrounds/mate/nature/Dune.jpg|dune grass against the sea|Marco Cogoni, Hylke Bons|GPL-2+"
  "fresh-flower|mate-backgrounds|/usr/share/backgrounds/mate/nature/FreshFlower.jpg|orange flower close-up|Jens Ansorg|GPL-2+"
  "lady-bird|mate-backgrounds|/usr/share/backgrounds/mate/nature/LadyBird.jpg|ladybird on a stem, blue flowers|Charles Barbin|GPL-2+"
  "rain-drops|mate-backgrounds|/usr/share/backgrounds/mate/nature/RainDrops.jpg|leaves with rain drops|blackcombwhistler07|GPL-2+"
  "two-wings|mate-backgrounds|/usr/share/backgrounds/mate/nature/TwoWings.jpg|dandelion seeds on an orange blur|Charles Barbin, Hylke Bons|GPL-2+"
  "yellow-flower|mate-backgrounds|/usr/share/backgrounds/mate/nature/YellowFlower.jpg|yellow petals on black|Charles Barbin|GPL-2+"
  "storm|mate-backgrounds|/usr/share/backgrounds/mate/nature/Storm.jpg|storm clouds over a road|Sergey Nazarov|GPL-2+"
  "forest-path|plasma-workspace-wallpapers|/usr/share/wallpapers/Path/contents/images/*|path through a forest|(metadata)|(metadata)"
  "fallen-leaf|plasma-workspace-wallpapers|/usr/share/wallpapers/FallenLeaf/contents/images/*|autumn leaves on the ground|(metadata)|(metadata)"
  "colorful-cups|plasma-workspace-wallpapers|/usr/share/wallpapers/ColorfulCups/contents/images/*|stacked plastic cups, saturated colours|(metadata)|(metadata)"
  "by-the-water|plasma-workspace-wallpapers|/usr/share/wallpapers/BytheWater/contents/images/*|jetty planks by a lake|(metadata)|(metadata)"
  "moss|plasma-workspace-wallpapers|/usr/share/wallpapers/summer_1am/contents/images/*|moss stars, fine texture|(metadata)|(metadata)"
  "evening-glow|plasma-workspace-wallpapers|/usr/share/wallpapers/EveningGlow/contents/images/*|rowing boats at sunset|(metadata)|(metadata)"
)

mate=/usr/share/backgrounds/mate
plasma=/usr/share/wallpapers
train_images=(
  "blinds|mate-backgrounds|$mate/nature/Blinds.jpg|close-up of a green leaf|Lennart Poettering, Andrea Cimitan|GPL-2+"
  "garden|mate-backgrounds|$mate/nature/Garden.jpg|red and orange marigold|Charles Barbin|GPL-2+"
  "green-meadow|mate-backgrounds|$mate/nature/GreenMeadow.jpg|blades of grass, close-up|Timothy Schellhase, Lapo Calamandrei|GPL-2+"
  "wood|mate-backgrounds|$mate/nature/Wood.jpg|pale wood grain|Jean-François Fortin Tam|GPL-2+"
  "elephants|mate-backgrounds|$mate/abstract/Elephants.jpg|painting of elephants in blue and grey|Wyng Stancikaite|GPL-2+"
  "altai|plasma-workspace-wallpapers|$plasma/Altai/contents/images/*|low-poly mountains over a lake (render)|(metadata)|(metadata)"
  "autumn|plasma-workspace-wallpapers|$plasma/Autumn/contents/images/*|painted tree in autumn colours|(metadata)|(metadata)"
  "canopee|plasma-workspace-wallpapers|$plasma/Canopee/contents/images/*|abstract render, green, yellow and blue|(metadata)|(metadata)"
  "cascade|plasma-workspace-wallpapers|$plasma/Cascade/contents/images/*|abstract render, blue and green hexagons|(metadata)|(metadata)"
  "cold-ripple|plasma-workspace-wallpapers|$plasma/ColdRipple/contents/images/*|jetty in grey fog|(metadata)|(metadata)"
  "darkest-hour|plasma-workspace-wallpapers|$plasma/DarkestHour/contents/images/*|lake at dusk, dark blue|(metadata)|(metadata)"
  "ice-cold|plasma-workspace-wallpapers|$plasma/IceCold/contents/images/*|abstract render, shades of blue|(metadata)|(metadata)"
  "kite|plasma-workspace-wallpapers|$plasma/Kite/contents/images/*|kite in a blue sky|(metadata)|(metadata)"
  "milky-way|plasma-workspace-wallpapers|$plasma/MilkyWay/contents/images/*|particles on a purple gradient|(metadata)|(metadata)"
  "one-stands-out|plasma-workspace-wallpapers|$plasma/OneStandsOut/contents/images/*|moss stars, one of them orange|(metadata)|(metadata)"
  "shell|plasma-workspace-wallpapers|$plasma/Shell/contents/images/*|abstract render, purple and blue facets|(metadata)|(metadata)"
  "volna|plasma-workspace-wallpapers|$plasma/Volna/contents/images/*|aerial view of a beach and waves|(metadata)|(metadata)"
  "honeywave|plasma-workspace-wallpapers|$plasma/Honeywave/contents/images/*|abstract render, orange and blue|(metadata)|(metadata)"
  "opal|plasma-workspace-wallpapers|$plasma/Opal/contents/images/*|abstract render, purple and orange|(metadata)|(metadata)"
  "kokkini|plasma-workspace-wallpapers|$plasma/Kokkini/contents/images/*|abstract render, red and blue|(metadata)|(metadata)"
  "grey|plasma-workspace-wallpapers|$plasma/Grey/contents/images/*|black and white architecture|(metadata)|(metadata)"
)
if [ "$set_name" = train ]; then
  images=("${train_images[@]}")
else
  images=("${eval_images[@]}")
fi

complete=1
for entry in "${images[@]}"; do
  [ -f "$out/${entry%%|*}.png" ] || complete=0
done
if [ $complete -eq 1 ] && [ -f "$out/LICENSES.md" ]; then
  echo "fetch-eval-images: $out already holds the ${#images[@]} images (delete it to rebuild)"
  exit 0
fi

if [ ! -d "$skimage_dir" ]; then
  echo "fetch-eval-images: $skimage_dir is missing: run scripts/install-deps.sh first" >&2
  exit 1
fi

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

# The root under which a package's files are: / when installed, else its unpacked .deb.
declare -A roots
package_root() {
  local pkg=$1
  if [ -n "${roots[$pkg]:-}" ]; then
    echo "${roots[$pkg]}"
    return
  fi
  if dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q 'install ok installed'; then
    roots[$pkg]=/
  else
    echo "fetch-eval-images: fetching $pkg (unpacked in a scratch folder, not installed)" >&2
    if ! (cd "$scratch" && apt-get download -qq "$pkg" >/dev/null 2>&1); then
      echo "fetch-eval-images: apt-get download $pkg failed; trying after apt-get update" >&2
      apt-get update -qq >/dev/null 2>&1 || true
      (cd "$scratch" && apt-get download -qq "$pkg" >/dev/null) || {
        echo "fetch-eval-images: cannot fetch $pkg" >&2
        exit 1
      }
    fi
    mkdir -p "$scratch/$pkg"
    dpkg-deb -x "$scratch"/"$pkg"_*.deb "$scratch/$pkg"
    rm -f "$scratch"/"$pkg"_*.deb
    roots[$pkg]=$scratch/$pkg
  fi
  echo "${roots[$pkg]}"
}

mkdir -p "$out"
manifest="$scratch/manifest.tsv"
: >"$manifest"
for entry in "${images[@]}"; do
  IFS='|' read -r name pkg path subject author licence <<<"$entry"
  if [ "$pkg" = python3-skimage ]; then
    root=/
  else
    root=$(package_root "$pkg")
    # Resolve the package_root cache in this shell too (the call above ran in a subshell).
    roots[$pkg]=$root
  fi
  printf '%s\t%s\t%s\t%s\t%s\t%s\t%s\n' "$name" "$pkg" "${root%/}$path" "$path" "$subject" \
    "$author" "$licence" >>"$manifest"
done

"$python" - "$manifest" "$out" "$size" "$set_name" <<'EOF'
# Crops, resizes and writes each image; writes LICENSES.md last (the mark of a complete set).
import glob, json, os, sys
from PIL import Image

manifest, out, size, set_name = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
rows = [line.rstrip("\n").split("\t") for line in open(manifest, encoding="utf-8")]
licence_rows = []
for name, pkg, pattern, shown, subject, author, licence in rows:
    matches = glob.glob(pattern)
    if not matches:
        sys.exit(f"fetch-eval-images: {pattern} not found in {pkg}")
    # The largest rendition of a wallpaper; a plain path has one match.
    def pixels(p):
        with Image.open(p) as im:
            return im.size[0] * im.size[1]
    src = os.path.realpath(max(matches, key=pixels))  # renditions are often symlinks
    if author == "(metadata)":  # a Plasma wallpaper: its metadata.json names author and licence
        meta_file = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(src))),
                                 "metadata.json")
        meta = json.load(open(meta_file, encoding="utf-8"))["KPlugin"]
        author = ", ".join(a["Name"] for a in meta.get("Authors", []))
        licence = meta.get("License", "see the package's copyright file")
        licence = {"LGPLv3": "LGPL-3 (wallpaper metadata; package copyright: GPL-2+)"}.get(
            licence, licence)
    with Image.open(src) as im:
        im.load()
        if im.mode in ("RGBA", "LA", "P"):
            im = im.convert("RGBA")
            white = Image.new("RGBA", im.size, (255, 255, 255, 255))
            im = Image.alpha_composite(white, im)
        im = im.convert("RGB")
        w, h = im.size
        s = min(w, h)
        left, top = (w - s) // 2, (h - s) // 2
        im = im.crop((left, top, left + s, top + s))
        if s != size:
            im = im.resize((size, size), Image.LANCZOS)
        tmp = os.path.join(out, f".{name}.png.tmp")
        im.save(tmp, format="PNG", optimize=True)
        os.replace(tmp, os.path.join(out, f"{name}.png"))
    shown_file = shown.replace("*", os.path.basename(src))
    licence_rows.append((name, subject, pkg, shown_file, f"{w}x{h}", author, licence))
    print(f"  {name}.png  <- {pkg}: {shown_file}")

title, note = {
    "eval": ("Evaluation images", "None is one of the bundled samples in `data/samples/`."),
    "train": ("Training images (`IMAGE_SET=train`)",
              "None is one of the evaluation images (`data/eval/`) or the bundled samples."),
}[set_name]
lines = [
    f"# {title}",
    "",
    f"Generated by `scripts/fetch-eval-images.sh`: {len(licence_rows)} colour images from Debian "
    f"packages, each centre-cropped to a square and resized to {size} px (Lanczos), alpha "
    "composited over white. Authors and licences as the packages state them (scikit-image's "
    "`skimage/data/_fetchers.py`; the Debian copyright file of mate-backgrounds; each Plasma "
    "wallpaper's `metadata.json`). " + note,
    "",
    "| file | subject | package: source file (original size) | author | licence |",
    "| --- | --- | --- | --- | --- |",
]
for name, subject, pkg, src, dims, author, licence in licence_rows:
    lines.append(f"| `{name}.png` | {subject} | {pkg}: `{src}` ({dims}) | {author} | {licence} |")
tmp = os.path.join(out, ".LICENSES.md.tmp")
with open(tmp, "w", encoding="utf-8") as f:
    f.write("\n".join(lines) + "\n")
os.replace(tmp, os.path.join(out, "LICENSES.md"))
EOF
echo "fetch-eval-images: wrote ${#images[@]} images and LICENSES.md to $out"

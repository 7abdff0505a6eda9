#!/usr/bin/env bash
# Installs the Debian packages fusedep builds, tests and runs with. Idempotent; run as root
# (or with sudo available). Skips apt entirely when everything is already present.
set -euo pipefail

packages=(
  build-essential cmake pkg-config make
  libtorch-dev libopenblas0-pthread      # networks and PPO; OpenBLAS instead of reference BLAS
  libcli11-dev nlohmann-json3-dev libfmt-dev libstb-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  liblcms2-dev                           # Little CMS: oracle for colour conversions in tests
  python3-skimage python3-numpy          # independent PSNR/SSIM reference values for fixtures
  clang-format                           # .ci/run fails on formatting drift
  chromium                               # headless check of eval's index.html (cli_eval_test)
  clang libclang-rt-dev libomp-dev       # make fuzz / make test: libFuzzer, ASan, UBSan, OpenMP
  prusa-slicer                           # slices the test meshes headless (fusedep paint's tests)
  cura-engine                            # slices them with Cura's engine too (definitions below)
  libtinyobjloader-dev libnanoflann-dev  # paint's mesh colour source: OBJ/MTL, nearest point
  libopencv-dev libopencv-contrib-dev    # calibrate: ArUco markers, homography, image warps
  libceres-dev                           # calibrate: robust least squares and covariances
)

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q 'install ok installed'; then
    missing+=("$p")
  fi
done

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
export DEBIAN_FRONTEND=noninteractive
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
else
  echo "install-deps: installing ${missing[*]}"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# CuraEngine slices headless only with Cura's machine definitions (fdmprinter.def.json and the
# extruder definitions it inherits), which Debian ships in the `cura` package, whose GUI brings
# hundreds of MB of Qt and Python. Its .deb is fetched (apt-get download: not installed) and only
# resources/definitions and resources/extruders are unpacked into $CURA_DEFS_ROOT, once. The
# tests look for fdmprinter.def.json in $FUSEDEP_CURA_DEFINITIONS, then in the cura package's
# folder, then in $CURA_DEFS_ROOT/definitions (tests/support/slices.h).
CURA_DEFS_ROOT=/usr/local/share/fusedep/cura
if [ -f /usr/share/cura/resources/definitions/fdmprinter.def.json ] ||
   [ -f "$CURA_DEFS_ROOT/definitions/fdmprinter.def.json" ]; then
  echo "install-deps: Cura definitions present"
else
  echo "install-deps: unpacking Cura's definitions into $CURA_DEFS_ROOT"
  scratch=$(mktemp -d)
  trap 'rm -rf "$scratch"' EXIT
  (cd "$scratch" && { apt-get download -qq cura 2>/dev/null ||
    { $SUDO apt-get update -qq && apt-get download -qq cura; }; })
  dpkg-deb --fsys-tarfile "$scratch"/cura_*.deb |
    tar -x -C "$scratch" ./usr/share/cura/resources/definitions ./usr/share/cura/resources/extruders
  # Staged beside the target and renamed, so an interrupted run leaves no half-filled folder.
  staged="$CURA_DEFS_ROOT.new.$$"
  $SUDO rm -rf "$staged"
  $SUDO mkdir -p "$staged"
  $SUDO cp -r "$scratch/usr/share/cura/resources/definitions" \
    "$scratch/usr/share/cura/resources/extruders" "$staged/"
  $SUDO rm -rf "$CURA_DEFS_ROOT"
  $SUDO mv "$staged" "$CURA_DEFS_ROOT"
fi

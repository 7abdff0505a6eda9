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

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
echo "install-deps: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update -qq
$SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"

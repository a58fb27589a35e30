#!/usr/bin/env bash
# Installs the Debian packages grains needs, only those that are missing.
# Idempotent: when everything is present it returns in well under a second.
# Usage: scripts/deps.sh [--with-lammps]
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config git
  libeigen3-dev libsuitesparse-dev libtomlplusplus-dev libcli11-dev libfmt-dev libhdf5-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  pybind11-dev python3-dev python3-scipy python3-pytest python3-nbconvert python3-ipykernel
  python3 python3-numpy python3-matplotlib python3-h5py
  openmpi-bin
)
if [[ "${1:-}" == "--with-lammps" ]]; then
  packages+=(lammps)
fi

missing=()
for p in "${packages[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done

if [[ ${#missing[@]} -eq 0 ]]; then
  exit 0
fi

echo "deps: installing ${missing[*]}"
sudo_cmd=()
if [[ $(id -u) -ne 0 ]]; then
  sudo_cmd=(sudo)
fi
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"

#!/bin/sh
# The figures of the original studies (SPEC §10) that grains reproduces so
# far, in quick mode (smaller samples and faster rates than the originals;
# see docs/reproduction.md). Ensembles resume: running it again redoes nothing
# that is finished.
#
#   scripts/figures.sh [OUT]      (default: results/figures; `make figures`)
set -eu
out=${1:-results/figures}
grains=${GRAINS:-build/bin/grains}
python=${PYTHON:-/usr/bin/python3}
here=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$out"
start=$(date +%s)

# 1. q(eps_2) of SRC for 1400 and 5600 disks.
"$grains" ensemble "$here/examples/paper/sizes.toml" --samples 1 --out "$out/sizes" -q
"$python" "$here/examples/paper/plot_sizes.py" "$out/sizes" "$out/fig1_sizes.png"

# 2. Mean ± r.m.s. bands for three sizes, the band width against N.
"$grains" ensemble "$here/examples/paper/bands.toml" --samples 4 --out "$out/bands" -q
cp "$out/bands/aggregate/stage1_src.png" "$out/fig2_bands.png"

echo "figures: $out/fig1_sizes.png $out/fig2_bands.png ($(( $(date +%s) - start )) s)"
if [ -f "$out/bands/aggregate/band_width_fit.json" ]; then
  echo "band width ~ N^b: $(grep exponent "$out/bands/aggregate/band_width_fit.json")"
fi

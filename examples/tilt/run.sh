#!/bin/sh
# The held sigma_12 = 0 (tilt = "auto", the default since 2026-12-18) against
# the rectangle of every earlier run (tilt = "fixed"), on the same seeds: an
# ensemble of periodic SRC (12 samples of 576 disks, gamma = 1e-3, to eps_2 =
# 0.02) and one of periodic SIC to failure (10 samples of 400 disks, dq =
# 0.05), each run with both settings, then compare.py's table and figure
# (docs/reproduction.md, "The residual shear stress of a rectangular cell").
#
#   examples/tilt/run.sh [OUT]        (default OUT: results/tilt; about 25 min on 2 cores)
#
# Ensembles resume: a second call redoes nothing that is finished.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-results/tilt}
grains=${GRAINS:-build/bin/grains}
python=${PYTHON:-/usr/bin/python3}
fixed="--set preparation.tilt=fixed --set stage.1.tilt=fixed"
"$grains" ensemble "$here/src.toml" --samples 12 --out "$out/src_auto" -q --no-pictures
"$grains" ensemble "$here/src.toml" --samples 12 --out "$out/src_fixed" -q --no-pictures $fixed
"$grains" ensemble "$here/sic.toml" --samples 10 --out "$out/sic_auto" -q --no-pictures
"$grains" ensemble "$here/sic.toml" --samples 10 --out "$out/sic_fixed" -q --no-pictures $fixed
"$python" "$here/compare.py" "$out" --out "$out/tilt.png"

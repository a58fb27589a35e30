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
"$python" "$here/examples/paper/figures.py" sweep "$out/sizes" "$out/fig1_sizes.png" \
  "SRC, mu = 0.5, kappa = 1e4, gamma = 1e-3"

# 2. Mean ± r.m.s. bands for three sizes, the band width against N.
"$grains" ensemble "$here/examples/paper/bands.toml" --samples 4 --out "$out/bands" -q
cp "$out/bands/aggregate/stage1_src.png" "$out/fig2_bands.png"

# 3. The effect of kappa on one sample.
"$grains" ensemble "$here/examples/paper/kappa.toml" --samples 1 --out "$out/kappa" -q
"$python" "$here/examples/paper/figures.py" sweep "$out/kappa" "$out/fig3_kappa.png" \
  "SRC of one sample of 1400 disks, mu = 0.5, gamma = 1e-3"

# 4. A SIC staircase with the static method overlaid (examples/static_vs_dynamic).
if [ ! -f "$out/static_vs_dynamic/static_vs_dynamic.png" ]; then
  GRAINS="$grains" PYTHON="$python" "$here/examples/static_vs_dynamic/run.sh" "$out/static_vs_dynamic" > /dev/null
fi
cp "$out/static_vs_dynamic/static_vs_dynamic.png" "$out/fig4_sic_static.png"

# 5. Creep episodes, and 6. random-load perturbations at q = 0.2 and 0.5
# (examples/creep.toml, examples/perturb.toml: their stage plots).
for study in creep perturb; do
  if [ ! -f "$out/$study/summary.json" ] || [ -f "$out/$study/checkpoint.h5" ]; then
    if [ -f "$out/$study/checkpoint.h5" ]; then
      "$grains" resume "$out/$study" -q
    else
      "$grains" run "$here/examples/$study.toml" --out "$out/$study" --force -q
    fi
  fi
done
"$python" "$here/examples/paper/figures.py" creep "$out/creep" "$out/fig5_creep.png"
"$python" "$here/examples/paper/figures.py" perturb "$out/perturb" "$out/fig6_perturb.png"

echo "figures in $out: fig1_sizes fig2_bands fig3_kappa fig4_sic_static fig5_creep fig6_perturb" \
  "($(( $(date +%s) - start )) s)"
if [ -f "$out/bands/aggregate/band_width_fit.json" ]; then
  echo "band width ~ N^b: $(grep exponent "$out/bands/aggregate/band_width_fit.json")"
fi

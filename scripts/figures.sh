#!/bin/sh
# The figures of the original studies (docs/model.md §10), see docs/reproduction.md.
# Quick mode (default): smaller samples and ensembles, larger load steps, and
# for some figures faster rates than the originals; about an hour on the
# 2-core machine. Full mode (--full): the sizes, rates and load steps of the
# original studies (examples/paper/full/); about 10 hours on 2 cores, see
# docs/reproduction.md for the expected time of each figure. Ensembles resume:
# running it again redoes nothing that is finished.
#
#   scripts/figures.sh [--full] [OUT]   (default OUT: results/figures, with
#                                        --full results/figures-full)
#   make figures, make figures-full
set -eu
mode=quick
if [ "${1:-}" = "--full" ]; then
  mode=full
  shift
fi
if [ "$mode" = full ]; then
  out=${1:-results/figures-full}
else
  out=${1:-results/figures}
fi
grains=${GRAINS:-build/bin/grains}
python=${PYTHON:-/usr/bin/python3}
here=$(cd "$(dirname "$0")/.." && pwd)
paper=$here/examples/paper
if [ "$mode" = full ]; then
  studies=$paper/full
  band_samples=10
  src_band_samples=32
  q1_samples=8
else
  studies=$paper
  band_samples=4
  src_band_samples=12
  q1_samples=4
fi
mkdir -p "$out"
out=$(cd "$out" && pwd)
start=$(date +%s)
lap=$start
took() {  # the time of one figure
  now=$(date +%s)
  echo "$1: $((now - lap)) s"
  lap=$now
}
# `grains run STUDY DIR [--set ...]` unless DIR holds a finished run; an
# interrupted one is resumed.
run_once() {
  study=$1
  dir=$2
  shift 2
  if [ -f "$dir/checkpoint.h5" ]; then
    "$grains" resume "$dir" -q
  elif [ ! -f "$dir/summary.json" ]; then
    "$grains" run "$study" --out "$dir" --force -q "$@"
  fi
}

# 1. q(eps_2) of SRC for 1400 and 5600 disks.
"$grains" ensemble "$studies/sizes.toml" --samples 1 --out "$out/sizes" -q
gamma=$(grep '^gamma' "$studies/sizes.toml" | sed 's/.*= *//')
"$python" "$paper/figures.py" sweep "$out/sizes" "$out/fig1_sizes.png" \
  "SRC, mu = 0.5, kappa = 1e4, gamma = $gamma"
took "fig1_sizes"

# 2. Mean ± r.m.s. bands for three sizes (walls, SIC), the band width against N.
"$grains" ensemble "$studies/bands.toml" --samples "$band_samples" --out "$out/bands" -q
cp "$out/bands/aggregate/stage1_sic.png" "$out/fig2_bands.png"
took "fig2_bands"

# 2b. The same in a cheaper setting: periodic SRC at gamma = 1e-3 (both modes;
# more samples in the full mode).
"$grains" ensemble "$paper/bands_src.toml" --samples "$src_band_samples" --out "$out/bands_src" -q
cp "$out/bands_src/aggregate/stage1_src.png" "$out/fig2b_bands_src.png"
took "fig2b_bands_src"

# 3. The effects of gamma, zeta and SIC on one sample: SIC (which prepares
# the sample), then SRC from its prepared.h5 at two gamma and two zeta.
run_once "$studies/sic.toml" "$out/rate_sic"
"$grains" ensemble "$studies/rate.toml" --samples 1 --out "$out/rate" -q \
  --set "sample.from=$out/rate_sic/prepared.h5"
"$python" "$paper/figures.py" rate "$out/rate" "$out/rate_sic" "$out/fig3_rate.png"
took "fig3_rate"

# 4. The effect of kappa on one sample.
"$grains" ensemble "$studies/kappa.toml" --samples 1 --out "$out/kappa" -q
gamma=$(grep '^gamma' "$studies/kappa.toml" | sed 's/.*= *//')
"$python" "$paper/figures.py" sweep "$out/kappa" "$out/fig4_kappa.png" \
  "SRC of one sample of 1400 disks, mu = 0.5, gamma = $gamma"
took "fig4_kappa"

# 5. A SIC staircase with the static method overlaid (examples/static_vs_dynamic;
# the same in both modes).
if [ ! -f "$out/static_vs_dynamic/static_vs_dynamic_series_a.png" ]; then
  GRAINS="$grains" PYTHON="$python" "$here/examples/static_vs_dynamic/run.sh" "$out/static_vs_dynamic" > /dev/null
fi
cp "$out/static_vs_dynamic/static_vs_dynamic.png" "$out/fig5_sic_static.png"
cp "$out/static_vs_dynamic/static_vs_dynamic_series_a.png" "$out/fig5b_series_a_static.png"
took "fig5_sic_static fig5b_series_a_static"

# 6. Creep episodes in both regimes, and 7. random-load perturbations at
# q = 0.2 and 0.5 (examples/creep.toml, examples/perturb.toml; the same in
# both modes).
run_once "$here/examples/creep.toml" "$out/creep"
"$python" "$paper/figures.py" creep "$out/creep" "$out/fig6_creep.png"
took "fig6_creep"
run_once "$here/examples/perturb.toml" "$out/perturb"
"$python" "$paper/figures.py" perturb "$out/perturb" "$out/fig7_perturb.png"
took "fig7_perturb"

# 8. q1, the end of the static range, as a statistic: series B (periodic,
# 1024 and 3025 disks; in the full mode also series A between walls).
"$grains" ensemble "$paper/q1_series_b.toml" --samples "$q1_samples" --out "$out/q1_b" -q
if [ "$mode" = full ]; then
  "$grains" ensemble "$paper/q1_series_a.toml" --samples "$q1_samples" --out "$out/q1_a" -q
  "$python" "$paper/figures.py" q1 "$out/fig8_q1_a.png" "series A (walls), static method, dq = 0.01" \
    "$out/q1_a" > "$out/fig8_q1_a.md"
fi
"$python" "$paper/figures.py" q1 "$out/fig8_q1_b.png" "series B (periodic), static method, dq = 0.01" \
  "$out/q1_b" > "$out/fig8_q1_b.md"
took "fig8_q1"

echo "figures ($mode mode) in $out: fig1_sizes fig2_bands fig2b_bands_src fig3_rate fig4_kappa" \
  "fig5_sic_static fig5b_series_a_static fig6_creep fig7_perturb fig8_q1 ($(( $(date +%s) - start )) s)"
for b in bands bands_src; do
  if [ -f "$out/$b/aggregate/band_width_fit.json" ]; then
    echo "$b: band width ~ N^b: $(grep exponent "$out/$b/aggregate/band_width_fit.json")"
  fi
done

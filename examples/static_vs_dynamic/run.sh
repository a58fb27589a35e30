#!/bin/sh
# Static versus dynamic (docs/model.md §8): one prepared sample; from it a SIC
# staircase (dynamic, each state to equilibrium) and the static method (no
# inertia, the contact network followed increment by increment); one figure
# of both q(eps_2) curves with the small-strain range blown up.
#
#   examples/static_vs_dynamic/run.sh [OUT]     (default: results/static_vs_dynamic)
#
# Writes OUT/prepared, OUT/sic, OUT/static (the usual outputs of grains) and
# OUT/static_vs_dynamic.png. Existing outputs are replaced (--force).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-results/static_vs_dynamic}
grains=${GRAINS:-build/bin/grains}
python=${PYTHON:-/usr/bin/python3}
"$grains" prepare "$here/sic.toml" --out "$out/prepared" --force -q
"$grains" run "$here/sic.toml" --out "$out/sic" --force -q --set "sample.from=$out/prepared/sample.h5"
"$grains" run "$here/static.toml" --out "$out/static" --force -q --set "sample.from=$out/prepared/sample.h5"
"$python" "$here/plot.py" "$out/sic/states.csv" "$out/static/states.csv" "$out/static/summary.json" \
  "$out/static_vs_dynamic.png"
echo "static_vs_dynamic: $out/static_vs_dynamic.png"

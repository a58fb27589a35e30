#!/bin/sh
# Static versus dynamic (docs/model.md §8): one prepared sample; from it a SIC
# staircase (dynamic, each state to equilibrium) and the static method (no
# inertia, the contact network followed increment by increment); one figure
# of both q(eps_2) curves with the small-strain range blown up. Then the same
# in the original's setting, series A (series_a_*.toml: 1024 disks between
# walls, dq = 1e-3), with the static method restarted after every
# rearrangement of the SIC staircase, and the state by state comparison.
#
#   examples/static_vs_dynamic/run.sh [OUT] [--no-series-a]
#                                             (default OUT: results/static_vs_dynamic)
#
# Writes OUT/prepared, OUT/sic, OUT/static (the usual outputs of grains),
# OUT/static_vs_dynamic.png, and OUT/series_a/{prepared,sic,static} with
# OUT/static_vs_dynamic_series_a.png and its comparison (.txt). Existing
# outputs are replaced (--force). The series A half takes about 30 minutes
# on one core (its SIC 25 minutes, with some 160 static restarts).
set -eu
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-results/static_vs_dynamic}
series_a=yes
[ "${2:-}" = "--no-series-a" ] && series_a=no
grains=${GRAINS:-build/bin/grains}
python=${PYTHON:-/usr/bin/python3}
"$grains" prepare "$here/sic.toml" --out "$out/prepared" --force -q
"$grains" run "$here/sic.toml" --out "$out/sic" --force -q --set "sample.from=$out/prepared/sample.h5"
"$grains" run "$here/static.toml" --out "$out/static" --force -q --set "sample.from=$out/prepared/sample.h5"
"$python" "$here/plot.py" "$out/sic/states.csv" "$out/static/states.csv" "$out/static/summary.json" \
  "$out/static_vs_dynamic.png"
echo "static_vs_dynamic: $out/static_vs_dynamic.png"
[ "$series_a" = yes ] || exit 0
a=$out/series_a
"$grains" prepare "$here/series_a_sic.toml" --out "$a/prepared" --force -q
"$grains" run "$here/series_a_static.toml" --out "$a/static" --force -q --no-pictures \
  --set "sample.from=$a/prepared/sample.h5"
"$grains" run "$here/series_a_sic.toml" --out "$a/sic" --force -q --no-pictures \
  --set "sample.from=$a/prepared/sample.h5"
"$python" "$here/plot_series_a.py" "$a/sic" "$a/static" "$out/static_vs_dynamic_series_a.png"
echo "static_vs_dynamic: $out/static_vs_dynamic_series_a.png"

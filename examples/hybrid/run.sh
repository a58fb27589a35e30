#!/bin/sh
# Hybrid against dynamic SIC (docs/performance.md, "Hybrid SIC"): ensembles of
# series A (1024 disks between walls, dq = 1e-3) and series B (1400 periodic
# disks, dq = 0.01), the same seeds run with method = "dynamic" and "hybrid",
# compared state by state and in the mean (compare.py).
#
#   examples/hybrid/run.sh [OUT] [SAMPLES]      (default results/hybrid, 4 samples)
#
# Writes OUT/{a,b}_{dynamic,hybrid} (grains ensemble outputs) and
# OUT/series_{a,b}.png with their tables (.png.txt). Running it again resumes
# (finished samples are kept). Dynamic series A takes about 25 minutes a sample
# on one core, the rest much less.
set -eu
here=$(cd "$(dirname "$0")" && pwd)
out=${1:-results/hybrid}
n=${2:-4}
grains=${GRAINS:-build/bin/grains}
python=${PYTHON:-/usr/bin/python3}
for series in a b; do
  for method in dynamic hybrid; do
    "$grains" ensemble "$here/series_$series.toml" --samples "$n" --out "$out/${series}_$method" -q \
      --no-pictures --set "stage.1.method=$method"
  done
  "$python" "$here/compare.py" "$out/${series}_dynamic" "$out/${series}_hybrid" "series $series" \
    "$out/series_$series.png"
done

#!/usr/bin/env bash
# Tiles a periodic text sample (docs/file-formats.md: "Lx Ly", then "x y d"
# per disk) NX x NY times: a periodic packing of the NX Lx x NY Ly cell, the
# same contacts in every tile. Disks are written tile by tile (as a user who
# tiles a packing would give them); grains sorts them into its own order.
#
# Usage: bench/make_tiled.sh SAMPLE NX NY > tiled.txt
#        bench/make_tiled.sh SAMPLE --size N > tiled.txt
# --size N picks the tiling of at least N disks closest to a square
# (NX = floor(sqrt(k)), NY = ceil(k / NX), k = ceil(N / n)): with the
# 5600-disk reference, 89600 -> 4 x 4, 358400 -> 8 x 8, 1000000 -> 13 x 14
# (1,019,200 disks).
set -euo pipefail
if [[ $# -ne 3 ]]; then
  echo "usage: $0 SAMPLE NX NY | $0 SAMPLE --size N" >&2
  exit 2
fi
src=$1
[[ -f $src ]] || { echo "no such sample: $src" >&2; exit 2; }
n=$(($(grep -cv '^[[:space:]]*\(#\|$\)' "$src") - 1))
if [[ $2 == --size ]]; then
  [[ $3 =~ ^[0-9]+$ && $3 -ge 1 ]] || { echo "--size = $3: must be a whole number >= 1" >&2; exit 2; }
  k=$(( ($3 + n - 1) / n ))
  nx=$(awk -v k=$k 'BEGIN {x = int(sqrt(k)); if (x < 1) x = 1; print x}')
  ny=$(( (k + nx - 1) / nx ))
else
  nx=$2 ny=$3
fi
for v in "$nx" "$ny"; do
  [[ $v =~ ^[0-9]+$ && $v -ge 1 ]] || { echo "tile count $v: must be a whole number >= 1" >&2; exit 2; }
done
echo "tiling $src ($n disks) $nx x $ny: $((n * nx * ny)) disks" >&2
awk -v nx="$nx" -v ny="$ny" '
  BEGIN { m = 0 }
  /^[[:space:]]*(#|$)/ { next }
  !have_box { lx = $1; ly = $2; have_box = 1; next }
  { x[m] = $1; y[m] = $2; d[m] = $3; m++ }
  END {
    printf "%.17g %.17g\n", nx * lx, ny * ly
    for (ty = 0; ty < ny; ty++)
      for (tx = 0; tx < nx; tx++)
        for (k = 0; k < m; k++)
          printf "%.17g %.17g %s\n", x[k] + tx * lx, y[k] + ty * ly, d[k]
  }' "$src"

#!/usr/bin/env bash
# Writes the LAMMPS data file (atom_style sphere) of a grains text sample:
#   bench/data/make_lammps_data.sh bench/data/dense_5600.txt > dense_5600.data
# Columns of an atom: id type diameter density x y z. The density written here
# (1.0) is replaced in in.bench_granular by `set density/disc` (m = d^2 in
# reduced units); the coordinates are copied as text, so both codes read the
# same numbers.
set -euo pipefail
[[ $# -eq 1 && -f $1 ]] || { echo "usage: $0 SAMPLE.txt > SAMPLE.data" >&2; exit 2; }
awk -v name="$(basename "$1")" '
NR == 1 { lx = $1; ly = $2; next }
NF == 3 { n++; x[n] = $1; y[n] = $2; d[n] = $3 }
END {
  printf "disks from %s\n\n%d atoms\n1 atom types\n\n", name, n
  printf "0 %s xlo xhi\n0 %s ylo yhi\n-0.5 0.5 zlo zhi\n\nAtoms # sphere\n\n", lx, ly
  for (k = 1; k <= n; k++) printf "%d 1 %s 1.0 %s %s 0.0\n", k, d[k], x[k], y[k]
}' "$1"

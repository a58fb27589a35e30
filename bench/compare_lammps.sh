#!/usr/bin/env bash
# Side-by-side throughput of grains and LAMMPS (Debian's `lammps`) on the
# reference workload of shared/bench/README.md, alternating the two codes
# (the machines are shared and noisy: only the ratio in one run is meaningful).
#
# Usage: bench/compare_lammps.sh [--rounds R] [--steps S] [--threads T] [--pin CORE]
# Installs lammps and openmpi-bin if missing (scripts/deps.sh --with-lammps),
# builds grains if needed. Prints each run, the medians, their ratios and the
# median of the ratios of each round.
# --pin CORE (one thread only) runs both codes on that core (taskset): the
# cores of a shared VM may differ in speed by 25% for minutes (docs/performance.md),
# and an unpinned one-thread run lands on either.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=3
steps=20000
threads=1
pin=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --rounds) rounds="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --pin) pin="$2"; shift 2 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
if [[ -n $pin && $threads -ne 1 ]]; then echo "--pin needs --threads 1" >&2; exit 2; fi
on_core=()
[[ -n $pin ]] && on_core=(taskset -c "$pin")
bench_dir=../shared/bench
[[ -f $bench_dir/dense_5600.txt ]] || { echo "missing $bench_dir/dense_5600.txt" >&2; exit 2; }
scripts/deps.sh --with-lammps
[[ -x build/bin/grains ]] || make build >/dev/null

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$bench_dir/in.bench_granular" "$bench_dir/dense_5600.data" "$work/"
# The faster LAMMPS style of the README: gran/hooke/history (damping per unit
# effective mass: gamma_n = 2 sqrt(K_N / m_eff) for two disks of diameter 0.75,
# i.e. critical for the mean pair; no tangential damping; same K_N, K_T, mu).
sed -e 's#^pair_style .*#pair_style      gran/hooke/history 1.0e4 1.0e4 377.1 0.0 0.5 1#' \
    -e '/^pair_coeff/s#.*#pair_coeff      * *#' "$work/in.bench_granular" > "$work/in.bench_hooke"
n=5600

lammps_run() {
  local cmd=(lmp -nocite -log none -in "$1" -var newt off -var skin 0.1
             -var nsteps "$steps" -var data dense_5600.data)
  if [[ $threads -gt 1 ]]; then
    cmd=(mpirun --allow-run-as-root --bind-to core -np "$threads" "${cmd[@]}")
  fi
  (cd "$work" && OMP_NUM_THREADS=1 "${on_core[@]}" "${cmd[@]}" 2>&1) | awk -v n=$n -v s=$steps \
    '/^Loop time of/ {printf "%.6g\n", n*s/$4}'
}

grains_run() {
  "${on_core[@]}" build/bin/grains bench --sample "$bench_dir/dense_5600.txt" --steps "$steps" --threads "$threads" |
    awk '/^particle_steps_per_second:/ {print $2}'
}

median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }

: > "$work/g" ; : > "$work/l" ; : > "$work/h" ; : > "$work/rl" ; : > "$work/rh"
for r in $(seq "$rounds"); do
  g=$(grains_run); l=$(lammps_run in.bench_granular); h=$(lammps_run in.bench_hooke)
  echo "round $r ($threads thread(s)): grains $g  lammps-granular $l  lammps-gran/hooke/history $h particle-steps/s"
  echo "$g" >> "$work/g"; echo "$l" >> "$work/l"; echo "$h" >> "$work/h"
  awk -v g="$g" -v l="$l" 'BEGIN {printf "%.6g\n", g/l}' >> "$work/rl"
  awk -v g="$g" -v h="$h" 'BEGIN {printf "%.6g\n", g/h}' >> "$work/rh"
done
gm=$(median < "$work/g"); lm=$(median < "$work/l"); hm=$(median < "$work/h")
echo "median grains:                    $gm"
echo "median lammps pair granular:      $lm"
echo "median lammps gran/hooke/history: $hm"
awk -v g="$gm" -v l="$lm" -v h="$hm" 'BEGIN {
  printf "ratio grains / lammps granular: %.2f\n", g/l
  printf "ratio grains / lammps gran/hooke/history: %.2f\n", g/h }'
echo "median of the rounds' ratios: grains / lammps granular $(median < "$work/rl" | awk '{printf "%.2f", $1}'), grains / gran/hooke/history $(median < "$work/rh" | awk '{printf "%.2f", $1}')"

#!/usr/bin/env bash
# Side-by-side throughput of grains and LAMMPS (Debian's `lammps`) on the
# reference workload of bench/data/README.md, alternating the two codes
# (the machines are shared and noisy: only the ratio in one run is meaningful).
#
# Usage: bench/compare_lammps.sh [--rounds R] [--steps S] [--threads T] [--pin CORE] [--size N]
#        bench/compare_lammps.sh --targets [--rounds R] [--steps S]
# Installs lammps and openmpi-bin if missing (scripts/deps.sh --with-lammps),
# builds grains if needed. Prints each run, the medians, their ratios and the
# median of the ratios of each round.
# --pin CORE (one thread only) runs both codes on that core (taskset): the
# cores of a shared VM may differ in speed by 25% for minutes (docs/performance.md),
# and an unpinned one-thread run lands on either.
# --size N runs the workload on the reference packing tiled to at least N
# disks (bench/make_tiled.sh: 89600 -> 4 x 4, 1000000 -> 13 x 14 = 1,019,200),
# made in a temporary folder, not kept; --steps then defaults to
# 20000 x 5600 / N (at least 100), the same work per run. On one thread it also
# prints each code's peak resident set per disk (/usr/bin/time).
# --targets checks grains's speed targets (docs/performance.md) against the best
# LAMMPS style (gran/hooke/history) measured in the same rounds: in each
# round LAMMPS and grains on one thread pinned to core 0, then to core 1,
# then grains on two threads (cores 0 and 1). One core: grains / LAMMPS on
# the same core >= 2. Two threads: grains on two threads / the faster of the
# two one-core LAMMPS runs of the round >= 1.8 x 2 = 3.6. The verdict is on
# the medians of the rounds' ratios.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=3
steps=""
size=""
threads=1
pin=""
targets=0
while [[ $# -gt 0 ]]; do
  case "$1" in
    --targets) targets=1; shift ;;
    --rounds) rounds="$2"; shift 2 ;;
    --steps) steps="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --pin) pin="$2"; shift 2 ;;
    --size) size="$2"; shift 2 ;;
    *) echo "unknown option $1" >&2; exit 2 ;;
  esac
done
if [[ -n $pin && $threads -ne 1 ]]; then echo "--pin needs --threads 1" >&2; exit 2; fi
if [[ -n $size && $targets -eq 1 ]]; then echo "--targets is for the reference packing (no --size)" >&2; exit 2; fi
if [[ -n $size && ! $size =~ ^[0-9]+$ ]]; then echo "--size = $size: must be a whole number" >&2; exit 2; fi
on_core=()
[[ -n $pin ]] && on_core=(taskset -c "$pin")
bench_dir=bench/data
[[ -f $bench_dir/dense_5600.txt ]] || { echo "missing $bench_dir/dense_5600.txt" >&2; exit 2; }
scripts/deps.sh --with-lammps
[[ -x build/bin/grains ]] || make build >/dev/null

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp "$bench_dir/in.bench_granular" "$work/"
sample="$bench_dir/dense_5600.txt"
if [[ -n $size ]]; then
  bench/make_tiled.sh "$sample" --size "$size" > "$work/tiled.txt"
  sample="$work/tiled.txt"
fi
n=$(($(grep -cv '^[[:space:]]*\(#\|$\)' "$sample") - 1))
[[ -n $steps ]] || steps=$(( n > 5600 ? 20000 * 5600 / n : 20000 ))
[[ $steps -ge 100 ]] || steps=100
"$bench_dir/make_lammps_data.sh" "$sample" > "$work/sample.data"
# Peak resident set of one-thread runs, where /usr/bin/time is there.
timer=()
[[ $threads -eq 1 && -x /usr/bin/time ]] && timer=(/usr/bin/time -f "peak_rss_kb %M" -o "$work/rss")
rss_per_disk() { [[ -s $work/rss ]] && awk -v n="$n" '/^peak_rss_kb/ {printf "%.0f", $2 * 1024 / n}' "$work/rss" || echo "-"; }
# The faster LAMMPS style of the README: gran/hooke/history (damping per unit
# effective mass: gamma_n = 2 sqrt(K_N / m_eff) for two disks of diameter 0.75,
# i.e. critical for the mean pair; no tangential damping; same K_N, K_T, mu).
sed -e 's#^pair_style .*#pair_style      gran/hooke/history 1.0e4 1.0e4 377.1 0.0 0.5 1#' \
    -e '/^pair_coeff/s#.*#pair_coeff      * *#' "$work/in.bench_granular" > "$work/in.bench_hooke"
bench/cpu.sh
echo "$n disks, $steps steps per run"

lammps_run() {
  local cmd=(lmp -nocite -log none -in "$1" -var newt off -var skin 0.1
             -var nsteps "$steps" -var data sample.data)
  if [[ $threads -gt 1 ]]; then
    cmd=(mpirun --allow-run-as-root --bind-to core -np "$threads" "${cmd[@]}")
  fi
  (cd "$work" && OMP_NUM_THREADS=1 "${on_core[@]}" "${timer[@]}" "${cmd[@]}" 2>&1) | awk -v n=$n -v s=$steps \
    '/^Loop time of/ {printf "%.6g\n", n*s/$4}'
}

grains_run() {
  "${on_core[@]}" "${timer[@]}" build/bin/grains bench --sample "$sample" --steps "$steps" --threads "$threads" |
    awk '/^particle_steps_per_second:/ {print $2}'
}

median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }

if [[ $targets -eq 1 ]]; then
  [[ $(nproc) -ge 2 ]] || { echo "--targets needs two cores" >&2; exit 2; }
  : > "$work/r0" ; : > "$work/r1" ; : > "$work/r2" ; : > "$work/g2"
  for r in $(seq "$rounds"); do
    threads=1
    on_core=(taskset -c 0); h0=$(lammps_run in.bench_hooke); g0=$(grains_run)
    on_core=(taskset -c 1); h1=$(lammps_run in.bench_hooke); g1=$(grains_run)
    threads=2
    on_core=(taskset -c 0,1); g2=$(grains_run)
    echo "round $r: core 0: grains $g0 lammps $h0; core 1: grains $g1 lammps $h1; two threads: grains $g2"
    awk -v g="$g0" -v h="$h0" 'BEGIN {printf "%.6g\n", g/h}' >> "$work/r0"
    awk -v g="$g1" -v h="$h1" 'BEGIN {printf "%.6g\n", g/h}' >> "$work/r1"
    awk -v g="$g2" -v a="$h0" -v b="$h1" 'BEGIN {printf "%.6g\n", g/(a > b ? a : b)}' >> "$work/r2"
    echo "$g2" >> "$work/g2"
  done
  r0=$(median < "$work/r0"); r1=$(median < "$work/r1"); r2=$(median < "$work/r2")
  verdict() { awk -v r="$1" -v t="$2" 'BEGIN {print (r >= t ? "met" : "NOT met")}'; }
  echo "median grains on two threads: $(median < "$work/g2") particle-steps/s"
  echo "one core, grains / LAMMPS gran/hooke/history: core 0 $(printf %.2f "$r0"), core 1 $(printf %.2f "$r1") (target 2: $(verdict "$r0" 2), $(verdict "$r1" 2))"
  echo "two threads, grains / faster one-core LAMMPS: $(printf %.2f "$r2") (target 3.6: $(verdict "$r2" 3.6))"
  exit 0
fi

: > "$work/g" ; : > "$work/l" ; : > "$work/h" ; : > "$work/rl" ; : > "$work/rh"
for r in $(seq "$rounds"); do
  g=$(grains_run); mg=$(rss_per_disk); l=$(lammps_run in.bench_granular); ml=$(rss_per_disk)
  h=$(lammps_run in.bench_hooke); mh=$(rss_per_disk)
  echo "round $r ($threads thread(s)): grains $g  lammps-granular $l  lammps-gran/hooke/history $h particle-steps/s"
  [[ ${#timer[@]} -gt 0 ]] && echo "  peak resident set per disk: grains $mg B, lammps-granular $ml B, lammps-gran/hooke/history $mh B"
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

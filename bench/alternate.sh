#!/usr/bin/env bash
# Two or more grains binaries on one workload, alternated round by round on
# one pinned core (a shared VM drifts by 25% within minutes: only binaries
# measured in the same rounds compare). Prints, per binary, the best and the
# median of the rounds and every round, in million particle-steps per second
# (grains bench's own timing of the stepping loop).
#
# Usage: bench/alternate.sh --sample S [--steps N] [--rounds R] [--pin CORE] BINARY...
# e.g.   cp build/bin/grains /tmp/grains.new   (and an older build as /tmp/grains.old)
#        bench/alternate.sh --sample bench/data/dense_5600.txt --steps 4000 --rounds 5 /tmp/grains.old /tmp/grains.new
set -euo pipefail
sample="" steps=4000 rounds=3 pin=0
bins=()
while [[ $# -gt 0 ]]; do
  case $1 in
    --sample) sample=$2; shift 2 ;;
    --steps) steps=$2; shift 2 ;;
    --rounds) rounds=$2; shift 2 ;;
    --pin) pin=$2; shift 2 ;;
    -h|--help) sed -n '2,11p' "$0"; exit 0 ;;
    *) bins+=("$1"); shift ;;
  esac
done
[[ -n $sample && -f $sample ]] || { echo "--sample: no such file: '$sample'" >&2; exit 2; }
[[ ${#bins[@]} -ge 1 ]] || { echo "no binaries given" >&2; exit 2; }
for b in "${bins[@]}"; do [[ -x $b ]] || { echo "not an executable: $b" >&2; exit 2; }; done
"$(dirname "$0")/cpu.sh"
declare -A res
for ((r = 1; r <= rounds; ++r)); do
  for b in "${bins[@]}"; do
    line=$(taskset -c "$pin" "$b" bench --sample "$sample" --steps "$steps" --threads 1 2>&1 |
           grep -E '^particle_steps_per_second:' || true)
    [[ -n $line ]] || { echo "$b: no figure from grains bench" >&2; exit 1; }
    res[$b]="${res[$b]:-} $(awk '{printf "%.2f", $2 / 1e6}' <<<"$line")"
  done
done
for b in "${bins[@]}"; do
  tr ' ' '\n' <<<"${res[$b]}" | grep . | sort -g |
    awk -v b="$b" '{a[NR] = $1} END {printf "%s: best %.2f, median %.2f; rounds, sorted:", b, a[NR], a[int((NR + 1) / 2)];
                    for (i = 1; i <= NR; i++) printf " %.2f", a[i]; printf "\n"}'
done

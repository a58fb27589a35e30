#!/usr/bin/env bash
# The 10^6-disk study of issue 20 (docs/performance.md, "A study of 10^6
# disks"): tiles the reference packing 13 x 14 (1,019,200 disks), compresses
# it to equilibrium at the preparation pressure (`grains prepare` of a loaded
# sample), then runs the SRC stage of examples/large/src_1m.toml on the
# prepared sample, each part stopped cleanly after its share of the time
# (SIGINT: the stage writes its checkpoint, `grains resume RESULTS/run`
# continues it), and renders the last snapshot. Prints the wall time of each
# part, the peak resident sets and the sizes of the outputs.
# Usage: bash examples/large/run.sh [RESULTS] [PREPARATION_SECONDS] [SRC_SECONDS]
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:-results/large_1m}
prep_limit=${2:-1800}
run_limit=${3:-3600}
[[ -x build/bin/grains ]] || make build >/dev/null
mkdir -p "$out"
sample="$out/tiled_1m.txt"
[[ -f $sample ]] || bench/make_tiled.sh bench/data/dense_5600.txt 13 14 > "$sample"
study=examples/large/src_1m.toml
part() {  # name limit command...: runs it under the limit, prints its time
  local name=$1 limit=$2 t0 rc=0
  shift 2
  t0=$(date +%s)
  /usr/bin/time -f "$name: peak resident set %M kB" timeout -s INT -k 300 "$limit" "$@" || rc=$?
  echo "$name: exit $rc after $(($(date +%s) - t0)) s (130 or 124: stopped at the time limit)"
}
part prepare "$prep_limit" build/bin/grains prepare "$study" --out "$out/prep" --set sample.from="$sample"
# A preparation stopped by its time limit leaves sample.failed.h5 (not in
# equilibrium), which a study refuses: the stage then starts from the tiled
# packing itself (`grains run` on a sample file skips the preparation).
prepared="$out/prep/sample.h5"
if [[ ! -f $prepared ]]; then
  echo "no equilibrium within the preparation's time: the SRC stage starts from the tiled packing"
  prepared=$sample
fi
part run "$run_limit" build/bin/grains run "$study" --out "$out/run" --set sample.from="$prepared"
du -sh "$out"/prep "$out"/run
find "$out" -type f -printf "%s\t%p\n" | sort -n | tail -14
snap=$(ls -t "$out"/run/snapshots/*.h5 2>/dev/null | head -1 || true)
[[ -n $snap ]] || snap=$(ls "$out"/prep/*.h5 | head -1)
part render 1800 build/bin/grains render "$snap" --out "$out/render_last.png" --force

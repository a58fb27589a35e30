#!/usr/bin/env bash
# The repository stands on its own: a clone of the committed tree into an
# empty temporary folder (nothing beside it, no ../shared) configures, builds
# the grains program and runs a short study and the benchmark on the reference
# packing of bench/data there. Exit 77 (skipped) when the source is not a git
# checkout (an unpacked archive has nothing to clone).
# Usage: clone_build.sh SOURCE_DIR
set -euo pipefail
src=$1
if ! git -C "$src" rev-parse --is-inside-work-tree >/dev/null 2>&1; then
  echo "skipped: $src is not a git checkout"
  exit 77
fi
top=$(mktemp -d)
trap 'rm -rf "$top"' EXIT
# --no-local: a real clone (objects copied), as from a remote host.
git clone -q --no-local "$src" "$top/grains"
[[ $(ls -A "$top") == grains ]] || { echo "FAIL: the temporary folder holds more than the clone"; exit 1; }
cd "$top/grains"
generator="Unix Makefiles"
command -v ninja >/dev/null 2>&1 && generator=Ninja
cmake -S . -B build -G "$generator" -DCMAKE_BUILD_TYPE=Release >cmake.log 2>&1 ||
  { cat cmake.log; echo "FAIL: configure in the clone"; exit 1; }
cmake --build build --target grains -j "$(nproc)" >build.log 2>&1 ||
  { tail -50 build.log; echo "FAIL: build in the clone"; exit 1; }
# A short study: a 150-disk gas prepared, then a short SRC stage.
cat > short.toml <<'TOML'
[sample]
n = 150
seed = 3
[integration]
threads = 1
[[stage]]
kind = "src"
gamma = 1e-3
eps2_max = 0.002
TOML
build/bin/grains run short.toml --out out --quiet --no-pictures ||
  { echo "FAIL: grains run in the clone"; exit 1; }
for f in study.toml summary.json series.csv states.csv prepared.h5 log.txt; do
  [[ -f out/$f ]] || { echo "FAIL: the run in the clone did not write $f"; exit 1; }
done
grep -q '"equilibrium"\|"stages"' out/summary.json || { echo "FAIL: summary.json has no stages"; exit 1; }
rate=$(build/bin/grains bench --sample bench/data/dense_5600.txt --steps 20 --threads 1 |
       awk '/^particle_steps_per_second:/ {print $2}')
[[ -n $rate ]] || { echo "FAIL: grains bench on bench/data/dense_5600.txt in the clone"; exit 1; }
# (to a file: grep -q would stop reading early, and pipefail count the writer's SIGPIPE)
bench/data/make_lammps_data.sh bench/data/dense_5600.txt > dense_5600.data &&
  grep -q '^5600 atoms$' dense_5600.data && [[ $(grep -c '^[0-9]* 1 ' dense_5600.data) -eq 5600 ]] ||
  { echo "FAIL: the LAMMPS data file of the reference packing"; exit 1; }
echo "clone of $(git rev-parse --short HEAD) builds and runs alone ($rate particle-steps/s on 20 steps)"

#!/bin/sh
# The pair loop of the force stage (system.cpp, the loop after its
# `#pragma GCC ivdep`) must be vectorized by the compiler: it was written
# without branches for that, and it silently stays scalar when something in
# the kernel stops the compiler's if-conversion (docs/performance.md, "The
# pair loop on AVX2": a division that could trap did, on AVX2 machines, for
# three days). Compiles system.cpp as the build does and reads GCC's
# vectorization report.
#
#   pair_loop_vectorized.sh SOURCE_DIR CXX FLAG...
set -eu
src=$1
cxx=$2
shift 2
file=$src/src/grains/system.cpp
line=$(grep -n '#pragma GCC ivdep' "$file" | head -1 | cut -d: -f1)
if [ -z "$line" ]; then
  echo "no '#pragma GCC ivdep' in $file: the pair loop is not marked" >&2
  exit 1
fi
line=$((line + 1))
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# Gathers need AVX2 (or AVX-512): without, GCC 12 leaves the loop scalar
# (the baseline x86-64, SSE2). Skipped there (77).
if ! echo | "$cxx" "$@" -dM -E -x c++ - | grep -q '__AVX2__'; then
  echo "the target has no AVX2: the pair loop is not expected to vectorize; skipped"
  exit 77
fi
"$cxx" "$@" -I"$src/src" -fopt-info-vec-all="$tmp/vec.txt" -c "$file" -o "$tmp/system.o"
# Every instantiation (two lever arms, rectangle and sheared cell) in full
# vectors (the 16-byte lines are the epilogues).
hits=$(grep -c -E "system.cpp:$line:[0-9]*: optimized: loop vectorized using (32|64) byte" "$tmp/vec.txt" || true)
if [ "$hits" -ge 4 ]; then
  grep "system.cpp:$line:[0-9]*: optimized: loop vectorized" "$tmp/vec.txt" | head -1
  echo "($hits instantiations vectorized)"
  exit 0
fi
echo "the pair loop (system.cpp:$line) is not vectorized with: $cxx $*" >&2
grep "system.cpp:$line:" "$tmp/vec.txt" | sort | uniq | head -20 >&2
exit 1

#!/usr/bin/env bash
# One line naming the machine a benchmark ran on (model, family and model
# numbers, the widest vector instruction set, the cores): the VMs of this
# project change between sessions (docs/performance.md: a Zen 3 and a Zen 5
# VM gave different ratios), so every printed figure says where it was taken.
set -euo pipefail
awk -F': *' -v cores="$(nproc)" '
  /^model name/ && !name {name = $2}
  /^cpu family/ && !fam {fam = $2}
  /^model[ \t]*:/ && !mod {mod = $2}
  /^flags/ && !isa {isa = ($2 ~ /(^| )avx512f( |$)/) ? "AVX-512" : ($2 ~ /(^| )avx2( |$)/) ? "AVX2" : "no AVX2"}
  END {printf "cpu: %s, family %s model %s, %s, %s cores\n", name, fam, mod, isa, cores}' /proc/cpuinfo

// One core's memory bandwidth reading S arrays at once, W of them also
// written (docs/performance.md, "The kick fused into the pair pass, and what
// else does not move the 10^6-disk step": the step's passes read 11-16
// arrays together). Not part of the build:
//   g++ -O3 -march=native -o /tmp/bandwidth bench/bandwidth.cpp
//   for s in 1 4 8 16 24 32; do taskset -c 0 /tmp/bandwidth $s 0; done
// Each array starts 64 + 64 s bytes into a page-aligned block (as the
// engine's StaggeredAllocator does); 1 GiB in all; best of three passes.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s ARRAYS [WRITTEN]\n", argv[0]);
    return 2;
  }
  const int arrays = std::atoi(argv[1]), written = argc > 2 ? std::atoi(argv[2]) : 0;
  if (arrays < 1 || written < 0 || written > arrays) return 2;
  const std::size_t total = std::size_t{128} << 20;  // doubles
  const std::size_t m = total / arrays / 8 * 8;
  std::vector<double*> a(arrays);
  for (int s = 0; s < arrays; ++s) {
    char* p = static_cast<char*>(std::aligned_alloc(4096, m * 8 + 8192));
    a[s] = reinterpret_cast<double*>(p + 64 + 64 * (s % 61));
    std::memset(a[s], 0, m * 8);
  }
  double best = 0.0, sink = 0.0;
  for (int rep = 0; rep < 3; ++rep) {
    double acc[8] = {0};
    const auto t0 = std::chrono::steady_clock::now();
    for (std::size_t k = 0; k < m; k += 8) {
      for (int s = 0; s < arrays; ++s) {
        double* __restrict q = a[s] + k;
        if (s < written) {
          for (int l = 0; l < 8; ++l) q[l] = q[l] * 0.5 + 1.0;
        } else {
          for (int l = 0; l < 8; ++l) acc[l] += q[l];
        }
      }
    }
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best = std::max(best, static_cast<double>(m) * arrays * 8 / sec / 1e9);
    for (double v : acc) sink += v;
  }
  std::printf("%2d arrays, %2d written: %.1f GB/s (the arrays' bytes per pass / time)%s\n", arrays, written,
              best, sink == 42.0 ? " " : "");
}

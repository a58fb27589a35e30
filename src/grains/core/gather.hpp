// Gather of 8-double records by index into one array per field (a transpose).
//
// The pair loop reads eight quantities of both grains of each pair from their
// 64-byte records (state.hpp, GrainHot). Left to the compiler, each quantity
// of each pair is one scalar load and one insert into a vector (GCC forms no
// hardware gather from a 64-byte stride): for 8 pairs and both grains, 128
// loads and 112 shuffles. Here the records are loaded whole and transposed
// in registers: with AVX-512 8 loads and 24 shuffles per 8 records, with
// AVX2 8 loads and 16 shuffles per 4; the pair loop then reads the fields
// contiguously (docs/performance.md, "Records gathered by a transpose").
// Pure data movement: the values, and so every bit of the step, are those of
// the records.
#pragma once
#include <cstddef>
#include <cstdint>

#if defined(__AVX512F__) || defined(__AVX2__)
// (GCC 12 warns of the AVX-512 intrinsics' own undefined operands, PR 105593:
// the warning's place is the header, so the header is read under the pragma.)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <immintrin.h>
#pragma GCC diagnostic pop
#endif

namespace grains {
// One name per instruction set (an inline namespace), so that translation
// units built for different ones (the tests build all three) never share a
// definition.
#if defined(__AVX512F__)
inline namespace gather_avx512 {
#elif defined(__AVX2__)
inline namespace gather_avx2 {
#else
inline namespace gather_scalar {
#endif

// out[f * stride + q] = records[8 * idx[q] + f] for q < m and f < 8.
// records: 64-byte aligned, 8 doubles per record; out: 64-byte aligned, stride
// a multiple of 8.
inline void gather_records8(const double* __restrict records, const std::uint32_t* __restrict idx,
                            std::size_t m, double* __restrict out, std::size_t stride) {
  std::size_t q = 0;
#if defined(__AVX512F__)
  for (; q + 8 <= m; q += 8) {
    __m512d r[8];
    for (int k = 0; k < 8; ++k) r[k] = _mm512_load_pd(records + 8 * std::size_t{idx[q + k]});
    // t[2a] = fields 0,2,4,6 of records 2a, 2a+1 (pairs in each 128-bit lane);
    // t[2a+1] = fields 1,3,5,7.
    __m512d t[8];
    for (int a = 0; a < 4; ++a) {
      t[2 * a] = _mm512_unpacklo_pd(r[2 * a], r[2 * a + 1]);
      t[2 * a + 1] = _mm512_unpackhi_pd(r[2 * a], r[2 * a + 1]);
    }
    // Lanes (0, 2) and (1, 3) of records 0-3 and 4-7, then of all eight.
    for (int odd = 0; odd < 2; ++odd) {
      const __m512d u0 = _mm512_shuffle_f64x2(t[odd], t[2 + odd], 0x88);      // f0, f4 | (odd: f1, f5)
      const __m512d u1 = _mm512_shuffle_f64x2(t[odd], t[2 + odd], 0xdd);      // f2, f6 | (f3, f7)
      const __m512d u2 = _mm512_shuffle_f64x2(t[4 + odd], t[6 + odd], 0x88);
      const __m512d u3 = _mm512_shuffle_f64x2(t[4 + odd], t[6 + odd], 0xdd);
      _mm512_store_pd(out + (0 + odd) * stride + q, _mm512_shuffle_f64x2(u0, u2, 0x88));
      _mm512_store_pd(out + (4 + odd) * stride + q, _mm512_shuffle_f64x2(u0, u2, 0xdd));
      _mm512_store_pd(out + (2 + odd) * stride + q, _mm512_shuffle_f64x2(u1, u3, 0x88));
      _mm512_store_pd(out + (6 + odd) * stride + q, _mm512_shuffle_f64x2(u1, u3, 0xdd));
    }
  }
#elif defined(__AVX2__)
  for (; q + 4 <= m; q += 4) {
    const double* p[4];
    for (int k = 0; k < 4; ++k) p[k] = records + 8 * std::size_t{idx[q + k]};
    for (int half = 0; half < 2; ++half) {  // fields 0-3, then 4-7
      const __m256d a = _mm256_load_pd(p[0] + 4 * half), b = _mm256_load_pd(p[1] + 4 * half);
      const __m256d c = _mm256_load_pd(p[2] + 4 * half), d = _mm256_load_pd(p[3] + 4 * half);
      const __m256d t0 = _mm256_unpacklo_pd(a, b), t1 = _mm256_unpackhi_pd(a, b);
      const __m256d t2 = _mm256_unpacklo_pd(c, d), t3 = _mm256_unpackhi_pd(c, d);
      double* o = out + 4 * half * stride + q;
      _mm256_store_pd(o, _mm256_permute2f128_pd(t0, t2, 0x20));
      _mm256_store_pd(o + stride, _mm256_permute2f128_pd(t1, t3, 0x20));
      _mm256_store_pd(o + 2 * stride, _mm256_permute2f128_pd(t0, t2, 0x31));
      _mm256_store_pd(o + 3 * stride, _mm256_permute2f128_pd(t1, t3, 0x31));
    }
  }
#endif
  for (; q < m; ++q) {
    const double* p = records + 8 * std::size_t{idx[q]};
    for (int f = 0; f < 8; ++f) out[f * stride + q] = p[f];
  }
}

}  // inline namespace
}  // namespace grains

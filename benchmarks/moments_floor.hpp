// The floor of one exact-moment evaluation: its exponentials and its depth-D products alone,
// compiled for one instruction set each (moments_floor_kernels.cpp, built once per ISA; see
// benchmarks/CMakeLists.txt). Only plain pointers and integers cross this interface, so the
// kernels of different ISAs (and their Eigen instantiations) never meet.
#pragma once

#include <cstddef>

namespace gpmpc_floor {

/// The kernels of one instruction set.
struct Kernels {
  /// "baseline" (SSE2), "avx2" (AVX2 + FMA) or "avx512" (AVX-512F/DQ + FMA).
  const char* isa;
  /// y[k] = exp(x[k]) for 0 ≤ k < n by a Cody–Waite kernel of this ISA (the algorithm and the
  /// clamp of gpmpc/moments/vector_exp.hpp, ≤ 2.2 ε).
  void (*exp)(const double* x, double* y, std::ptrdiff_t n);
  /// The same by glibc's libmvec at this ISA, or nullptr where it is not available.
  void (*exp_libmvec)(const double* x, double* y, std::ptrdiff_t n);
  /// The same by SLEEF's 1-ulp exp at this ISA (Sleef_expd{2,4,8}_u10{sse2,avx2,avx512f}), or
  /// nullptr where it is not available.
  void (*exp_sleef)(const double* x, double* y, std::ptrdiff_t n);
  /// A workspace holding random operands of the products of one evaluation on nz outputs of
  /// sizes[0..nz) points in dim dimensions, with Qij built in column panels of panel_width.
  void* (*products_create)(std::ptrdiff_t dim, const std::ptrdiff_t* sizes, std::ptrdiff_t nz,
                           std::ptrdiff_t panel_width);
  /// Runs the products once; returns a checksum (so that nothing is optimised away).
  double (*products_run)(void* plan);
  /// The floating-point operations products_run performs.
  double (*products_flops)(const void* plan);
  void (*products_destroy)(void* plan);
  /// For comparison: Qii's cross term of the largest output as one unpanelled GEMM,
  /// (N × D) · (D × N); returns a checksum.
  double (*whole_gemm_run)(void* plan);
  /// Its floating-point operations, 2 D N².
  double (*whole_gemm_flops)(const void* plan);
};

}  // namespace gpmpc_floor

extern "C" {
/// Always available: compiled with the build's own flags.
const gpmpc_floor::Kernels* gpmpc_floor_kernels_baseline();
/// Defined when GPMPC_FLOOR_HAS_AVX2 / GPMPC_FLOOR_HAS_AVX512; call only if the CPU has the ISA.
const gpmpc_floor::Kernels* gpmpc_floor_kernels_avx2();
const gpmpc_floor::Kernels* gpmpc_floor_kernels_avx512();
}

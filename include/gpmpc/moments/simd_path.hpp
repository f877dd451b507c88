/// \file
/// The instruction sets the exact moments' kernels run at (vector_exp.hpp,
/// detail/panel_kernels.hpp): chosen once at run time from what the CPU supports, whatever
/// the build's -march, so that a library built for the x86-64 baseline runs at the CPU's width.
#pragma once

#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)
#define GPMPC_X86_SIMD 1
#else
#define GPMPC_X86_SIMD 0
#endif

namespace gpmpc {

/// The kernels of the exact moments (eq. (10a), (10f,g)) for Scalar = double.
enum class SimdPath {
  baseline,  ///< SSE2 exponentials and Eigen's products at the build's flags (any CPU).
  avx2,      ///< AVX2 + FMA: four lanes, fused exponent, exp and reduction.
  avx512     ///< AVX-512F: the same on eight lanes.
};

/// The enumerator's name, e.g. "avx512".
inline const char* to_string(SimdPath path) {
  switch (path) {
    case SimdPath::baseline:
      return "baseline";
    case SimdPath::avx2:
      return "avx2";
    case SimdPath::avx512:
      return "avx512";
  }
  return "unknown";
}

/// Whether this CPU (and OS) runs `path`; baseline always.
inline bool simd_path_supported(SimdPath path) {
#if GPMPC_X86_SIMD
  switch (path) {
    case SimdPath::baseline:
      return true;
    case SimdPath::avx2:
      return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    case SimdPath::avx512:
      return __builtin_cpu_supports("avx512f");
  }
  return false;
#else
  return path == SimdPath::baseline;
#endif
}

/// The widest path this CPU runs, asked once.
inline SimdPath widest_simd_path() {
  static const SimdPath widest = simd_path_supported(SimdPath::avx512) ? SimdPath::avx512
                                 : simd_path_supported(SimdPath::avx2) ? SimdPath::avx2
                                                                       : SimdPath::baseline;
  return widest;
}

}  // namespace gpmpc

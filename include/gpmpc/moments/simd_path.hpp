/// \file
/// The instruction sets the exact moments' kernels run at (vector_exp.hpp,
/// detail/panel_kernels.hpp): chosen once at run time from what the CPU supports, whatever
/// the build's -march, so that a library built for the x86-64 baseline runs at the CPU's width.
#pragma once

#include <stdexcept>
#include <string>

/// 1 where the AVX2 and AVX-512 kernels can be compiled (GCC or Clang on x86-64), else 0:
/// then only the baseline path exists.
#if (defined(__GNUC__) || defined(__clang__)) && defined(__x86_64__)
#define GPMPC_X86_SIMD 1
#else
#define GPMPC_X86_SIMD 0
#endif

#if GPMPC_X86_SIMD
// Around the kernels compiled for AVX2 + FMA and for AVX-512F whatever the build's -march
// (detail/simd_vector.hpp), which are only called on a SimdPath the CPU supports: every
// function defined between GPMPC_AVX2_REGION_BEGIN (or GPMPC_AVX512_REGION_BEGIN) and
// GPMPC_TARGET_REGION_END is compiled for that set. The kernels pass vectors only between
// themselves, so GCC's note that such a signature's ABI differs without AVX is moot; and
// GCC 12's AVX-512 intrinsics pass an uninitialised vector as the unused merge source of
// unmasked operations (_mm512_undefined_pd), which -Wall reports once they are inlined.
#if defined(__clang__)
#define GPMPC_AVX2_REGION_BEGIN \
  _Pragma("clang attribute push(__attribute__((target(\"avx2,fma\"))), apply_to = function)")
#define GPMPC_AVX512_REGION_BEGIN \
  _Pragma(                        \
      "clang attribute push(__attribute__((target(\"avx512f,avx2,fma\"))), apply_to = function)")
#define GPMPC_TARGET_REGION_END _Pragma("clang attribute pop")
#else
#define GPMPC_TARGET_REGION_DIAGNOSTICS                                        \
  _Pragma("GCC diagnostic push") _Pragma("GCC diagnostic ignored \"-Wpsabi\"") \
      _Pragma("GCC diagnostic ignored \"-Wuninitialized\"")                    \
          _Pragma("GCC diagnostic ignored \"-Wmaybe-uninitialized\"")
#define GPMPC_AVX2_REGION_BEGIN \
  GPMPC_TARGET_REGION_DIAGNOSTICS _Pragma("GCC push_options") _Pragma("GCC target(\"avx2,fma\")")
#define GPMPC_AVX512_REGION_BEGIN                             \
  GPMPC_TARGET_REGION_DIAGNOSTICS _Pragma("GCC push_options") \
      _Pragma("GCC target(\"avx512f,avx2,fma\")")
#define GPMPC_TARGET_REGION_END _Pragma("GCC pop_options") _Pragma("GCC diagnostic pop")
#endif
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

/// Throws std::invalid_argument naming `path` if this CPU does not run it.
inline void require_simd_path(SimdPath path) {
  if (!simd_path_supported(path))
    throw std::invalid_argument(std::string("MomentEvaluator: this CPU does not run SimdPath::") +
                                to_string(path));
}

/// The widest path this CPU runs, asked once.
inline SimdPath widest_simd_path() {
  static const SimdPath widest = simd_path_supported(SimdPath::avx512) ? SimdPath::avx512
                                 : simd_path_supported(SimdPath::avx2) ? SimdPath::avx2
                                                                       : SimdPath::baseline;
  return widest;
}

}  // namespace gpmpc

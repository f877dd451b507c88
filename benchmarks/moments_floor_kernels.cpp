// The floor kernels of moments_floor.hpp for the ISA this file is compiled for: built once
// with the build's flags (into moments_benchmark) and once each with -mavx2 -mfma and
// -mavx512f -mavx512dq (as shared libraries of hidden visibility, so that their Eigen
// instantiations cannot replace the evaluator's; benchmarks/CMakeLists.txt). Which one is
// compiled is chosen by GPMPC_FLOOR_ISA_AVX2 / GPMPC_FLOOR_ISA_AVX512.
#include <Eigen/Core>
#include <algorithm>
#include <cstddef>
#include <random>
#include <vector>

#include "gpmpc/moments/vector_exp.hpp"
#include "moments_floor.hpp"

#if defined(GPMPC_FLOOR_HAS_SLEEF) && GPMPC_X86_SIMD
#include <sleef.h>
#endif

#if defined(GPMPC_FLOOR_ISA_AVX512)
#if !defined(__AVX512F__) || !defined(__AVX512DQ__) || !defined(__FMA__)
#error "GPMPC_FLOOR_ISA_AVX512 needs -mavx512f -mavx512dq -mfma"
#endif
#define GPMPC_FLOOR_NAME avx512
#define GPMPC_FLOOR_ENTRY gpmpc_floor_kernels_avx512
#elif defined(GPMPC_FLOOR_ISA_AVX2)
#if !defined(__AVX2__) || !defined(__FMA__)
#error "GPMPC_FLOOR_ISA_AVX2 needs -mavx2 -mfma"
#endif
#define GPMPC_FLOOR_NAME avx2
#define GPMPC_FLOOR_ENTRY gpmpc_floor_kernels_avx2
#else
#define GPMPC_FLOOR_NAME baseline
#define GPMPC_FLOOR_ENTRY gpmpc_floor_kernels_baseline
#endif
#define GPMPC_FLOOR_STR2(x) #x
#define GPMPC_FLOOR_STR(x) GPMPC_FLOOR_STR2(x)

#if defined(GPMPC_FLOOR_HAS_LIBMVEC) && GPMPC_X86_SIMD
// glibc's vector exp (x86_64 vector function ABI: b = SSE2, d = AVX2, e = AVX-512).
extern "C" __m128d _ZGVbN2v_exp(__m128d);
#if defined(GPMPC_FLOOR_ISA_AVX2) || defined(GPMPC_FLOOR_ISA_AVX512)
extern "C" __m256d _ZGVdN4v_exp(__m256d);
#endif
#if defined(GPMPC_FLOOR_ISA_AVX512)
extern "C" __m512d _ZGVeN8v_exp(__m512d);
#endif
#endif

namespace {

using Index = Eigen::Index;
using Matrix = Eigen::MatrixXd;

#if defined(GPMPC_FLOOR_ISA_AVX512)
// vector_exp.hpp's AVX-512F kernel (the evaluator's).
inline __m512d exp8(__m512d x) { return gpmpc::detail::avx512::exp(x); }

// Two independent vectors per iteration for ILP; the tail by one masked vector.
template <typename Exp8>
void exp_loop(const double* x, double* y, std::ptrdiff_t n, Exp8 f) {
  std::ptrdiff_t i = 0;
  for (; i + 16 <= n; i += 16) {
    const __m512d a = f(_mm512_loadu_pd(x + i)), b = f(_mm512_loadu_pd(x + i + 8));
    _mm512_storeu_pd(y + i, a);
    _mm512_storeu_pd(y + i + 8, b);
  }
  for (; i + 8 <= n; i += 8) _mm512_storeu_pd(y + i, f(_mm512_loadu_pd(x + i)));
  if (i < n) {
    const __mmask8 m = static_cast<__mmask8>((1u << (n - i)) - 1);
    _mm512_mask_storeu_pd(y + i, m, f(_mm512_maskz_loadu_pd(m, x + i)));
  }
}

void exp_kernel(const double* x, double* y, std::ptrdiff_t n) { exp_loop(x, y, n, exp8); }
#if defined(GPMPC_FLOOR_HAS_LIBMVEC)
void exp_libmvec(const double* x, double* y, std::ptrdiff_t n) {
  exp_loop(x, y, n, [](__m512d v) { return _ZGVeN8v_exp(v); });
}
#define GPMPC_FLOOR_LIBMVEC exp_libmvec
#endif
#if defined(GPMPC_FLOOR_HAS_SLEEF)
void exp_sleef(const double* x, double* y, std::ptrdiff_t n) {
  exp_loop(x, y, n, [](__m512d v) { return Sleef_expd8_u10avx512f(v); });
}
#define GPMPC_FLOOR_SLEEF exp_sleef
#endif

#elif GPMPC_X86_SIMD
// AVX2 + FMA or SSE2: vector_exp.hpp's own kernels, four or two lanes, two vectors per
// iteration, the tail through one padded vector.
#if defined(GPMPC_FLOOR_ISA_AVX2)
using Packet = __m256d;
constexpr std::ptrdiff_t lanes = 4;
inline Packet load(const double* p) { return _mm256_loadu_pd(p); }
inline void store(double* p, Packet v) { _mm256_storeu_pd(p, v); }
inline Packet exp_packet(Packet v) { return gpmpc::detail::avx2::exp(v); }
#if defined(GPMPC_FLOOR_HAS_LIBMVEC)
inline Packet exp_packet_libmvec(Packet v) { return _ZGVdN4v_exp(v); }
#endif
#if defined(GPMPC_FLOOR_HAS_SLEEF)
inline Packet exp_packet_sleef(Packet v) { return Sleef_expd4_u10avx2(v); }
#endif
#else
using Packet = __m128d;
constexpr std::ptrdiff_t lanes = 2;
inline Packet load(const double* p) { return _mm_loadu_pd(p); }
inline void store(double* p, Packet v) { _mm_storeu_pd(p, v); }
inline Packet exp_packet(Packet v) { return gpmpc::detail::sse2::exp(v); }
#if defined(GPMPC_FLOOR_HAS_LIBMVEC)
inline Packet exp_packet_libmvec(Packet v) { return _ZGVbN2v_exp(v); }
#endif
#if defined(GPMPC_FLOOR_HAS_SLEEF)
inline Packet exp_packet_sleef(Packet v) { return Sleef_expd2_u10sse2(v); }
#endif
#endif

template <typename F>
void exp_loop(const double* x, double* y, std::ptrdiff_t n, F f) {
  std::ptrdiff_t i = 0;
  for (; i + 2 * lanes <= n; i += 2 * lanes) {
    const Packet a = f(load(x + i)), b = f(load(x + i + lanes));
    store(y + i, a);
    store(y + i + lanes, b);
  }
  for (; i + lanes <= n; i += lanes) store(y + i, f(load(x + i)));
  if (i < n) {
    alignas(32) double pad[lanes] = {};
    std::copy(x + i, x + n, pad);
    store(pad, f(load(pad)));
    std::copy(pad, pad + (n - i), y + i);
  }
}

void exp_kernel(const double* x, double* y, std::ptrdiff_t n) {
  exp_loop(x, y, n, [](Packet v) { return exp_packet(v); });
}
#if defined(GPMPC_FLOOR_HAS_LIBMVEC)
void exp_libmvec(const double* x, double* y, std::ptrdiff_t n) {
  exp_loop(x, y, n, [](Packet v) { return exp_packet_libmvec(v); });
}
#define GPMPC_FLOOR_LIBMVEC exp_libmvec
#endif
#if defined(GPMPC_FLOOR_HAS_SLEEF)
void exp_sleef(const double* x, double* y, std::ptrdiff_t n) {
  exp_loop(x, y, n, [](Packet v) { return exp_packet_sleef(v); });
}
#define GPMPC_FLOOR_SLEEF exp_sleef
#endif

#else
// Off x86-64: Eigen's vectorised exp, with the same clamp.
void exp_kernel(const double* x, double* y, std::ptrdiff_t n) {
  Eigen::Map<Eigen::ArrayXd>(y, n) = Eigen::Map<const Eigen::ArrayXd>(x, n)
                                         .max(gpmpc::detail::kExpLowest)
                                         .min(gpmpc::detail::kExpHighest)
                                         .exp();
}
#endif

#if !defined(GPMPC_FLOOR_LIBMVEC)
#define GPMPC_FLOOR_LIBMVEC nullptr
#endif
#if !defined(GPMPC_FLOOR_SLEEF)
#define GPMPC_FLOOR_SLEEF nullptr
#endif

// The depth-D products of one exact evaluation on the GEMM-panel path, with the shapes and
// the Eigen calls of detail/exact_moments.hpp and detail/panel_pair_reduction.hpp, on random
// operands of the same sizes:
//   per output i   L⁻¹ζi, a D × D triangular solve on D × Ni              (10a, e)
//   per pair i ≤ j (Hii − Λi⁻¹)ζi and, if i ≠ j, (Hjj − Λj⁻¹)ζj: D × D · D × N (the row and
//                  column terms of the exponent); Hij ζj: D × D · D × Nj (the cross term)
//                  Qij's cross term ζiᵀ(Hij ζj) in column panels: for i = j only the rows from
//                  each panel's first column down, (Ni − c0) × D · D × nc
class ProductPlan {
 public:
  ProductPlan(Index dim, const std::ptrdiff_t* sizes, Index nz, Index panel_width)
      : dim_(dim), panel_width_(panel_width) {
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1, 1);
    auto random = [&](Index r, Index c) {
      Matrix m(r, c);
      for (Index k = 0; k < m.size(); ++k) m.data()[k] = u(rng);
      return m;
    };
    Index n_max = 0;
    for (Index i = 0; i < nz; ++i) {
      zeta_.push_back(random(dim, sizes[i]));
      n_max = std::max<Index>(n_max, sizes[i]);
    }
    factor_ = random(dim, dim);
    factor_.diagonal().array() += 2 * dim;  // well conditioned
    form_ = random(dim, dim);
    cross_form_ = random(dim, dim);
    solved_ = Matrix::Zero(dim, n_max);
    form_zeta_ = Matrix::Zero(dim, n_max);
    cross_zeta_ = Matrix::Zero(dim, n_max);
    panel_ = Matrix::Zero(n_max, panel_width);
    whole_ = Matrix::Zero(n_max, n_max);
    for (Index i = 0; i < nz; ++i)
      if (sizes[i] == n_max) largest_ = i;
  }

  double run() {
    double check = 0;
    const Index nz = Index(zeta_.size());
    for (Index i = 0; i < nz; ++i) {
      const Index n = zeta(i).cols();
      auto y = solved_.leftCols(n);
      y = zeta(i);
      factor_.triangularView<Eigen::Lower>().solveInPlace(y);
      check += y(0, n - 1);
    }
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j) {
        const Index ni = zeta(i).cols(), nj = zeta(j).cols();
        form_zeta_.leftCols(ni).noalias() = form_ * zeta(i);
        check += form_zeta_(0, ni - 1);
        if (i != j) {
          form_zeta_.leftCols(nj).noalias() = form_ * zeta(j);
          check += form_zeta_(0, nj - 1);
        }
        auto hz = cross_zeta_.leftCols(nj);
        hz.noalias() = cross_form_ * zeta(j);
        for (Index c0 = 0; c0 < nj; c0 += panel_width_) {
          const Index nc = std::min(panel_width_, nj - c0);
          const Index r0 = i == j ? c0 : 0, nr = ni - r0;
          auto e = panel_.topLeftCorner(nr, nc);
          e.noalias() = zeta(i).middleCols(r0, nr).transpose() * hz.middleCols(c0, nc);
          check += e(nr - 1, nc - 1);
        }
      }
    return check;
  }

  double whole_gemm() {
    const Index n = zeta(largest_).cols();
    whole_.noalias() = zeta(largest_).transpose() * cross_zeta_.leftCols(n);
    return whole_(n - 1, n - 1);
  }
  double whole_gemm_flops() const {
    const double n = double(zeta(largest_).cols());
    return 2 * double(dim_) * n * n;
  }

  double flops() const {
    const double d = double(dim_);
    double f = 0;
    const Index nz = Index(zeta_.size());
    for (Index i = 0; i < nz; ++i) f += d * d * double(zeta_[std::size_t(i)].cols());
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j) {
        const double ni = double(zeta_[std::size_t(i)].cols());
        const double nj = double(zeta_[std::size_t(j)].cols());
        f += 2 * d * d * (i == j ? 2 * ni : ni + 2 * nj);
        for (Index c0 = 0; c0 < Index(nj); c0 += panel_width_) {
          const double nc = double(std::min(panel_width_, Index(nj) - c0));
          f += 2 * d * (i == j ? ni - double(c0) : ni) * nc;
        }
      }
    return f;
  }

 private:
  const Matrix& zeta(Index i) const { return zeta_[std::size_t(i)]; }

  Index dim_, panel_width_;
  Index largest_ = 0;         // the output with the largest dictionary
  std::vector<Matrix> zeta_;  // ζi, D × Ni
  Matrix factor_;             // the lower triangle is L
  Matrix form_, cross_form_;  // D × D
  Matrix solved_, form_zeta_, cross_zeta_, panel_, whole_;
};

void* products_create(std::ptrdiff_t dim, const std::ptrdiff_t* sizes, std::ptrdiff_t nz,
                      std::ptrdiff_t panel_width) {
  return new ProductPlan(dim, sizes, nz, panel_width);
}
double products_run(void* plan) { return static_cast<ProductPlan*>(plan)->run(); }
double products_flops(const void* plan) { return static_cast<const ProductPlan*>(plan)->flops(); }
void products_destroy(void* plan) { delete static_cast<ProductPlan*>(plan); }
double whole_gemm_run(void* plan) { return static_cast<ProductPlan*>(plan)->whole_gemm(); }
double whole_gemm_flops(const void* plan) {
  return static_cast<const ProductPlan*>(plan)->whole_gemm_flops();
}

const gpmpc_floor::Kernels kernels = {GPMPC_FLOOR_STR(GPMPC_FLOOR_NAME),
                                      exp_kernel,
                                      GPMPC_FLOOR_LIBMVEC,
                                      GPMPC_FLOOR_SLEEF,
                                      products_create,
                                      products_run,
                                      products_flops,
                                      products_destroy,
                                      whole_gemm_run,
                                      whole_gemm_flops};

}  // namespace

extern "C" __attribute__((visibility("default"))) const gpmpc_floor::Kernels* GPMPC_FLOOR_ENTRY() {
  return &kernels;
}

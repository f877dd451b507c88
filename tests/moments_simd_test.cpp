// The SIMD paths of the exact moments (SimdPath: AVX2 + FMA, AVX-512F) against the baseline
// path and against an independent long-double evaluation of eq. (10a)–(10c), with tolerances
// from the rounding bound of docs/performance.md ("The SIMD paths of the exact moments").
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "gpmpc/moments/evaluator.hpp"
#include "support/allocation_counter.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {

using test::random_covariance;
using test::random_gp_model;
using test::random_vector;

using Real = long double;
using VectorL = Eigen::Matrix<Real, Eigen::Dynamic, 1>;
using MatrixL = Eigen::Matrix<Real, Eigen::Dynamic, Eigen::Dynamic>;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kExpError = 2.2 * kEps;  // the Cody–Waite kernels' relative error

// γ_k = kε / (1 − kε), the bound of k successive roundings.
double gamma(double k) { return k * kEps / (1 - k * kEps); }

const std::vector<SimdPath> kPaths = {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512};

// ---------------------------------------------------------------------------------------------
// The reference: (10a)–(10c) in long double from the model's dictionaries, hyperparameters,
// β and K⁻¹, with Qij in the closed form of Deisenroth et al. (PILCO):
//   Qij(τ, τ') = ki(xτ, μ) kj(xτ', μ) |R|^(−½) exp(½ zᵀ R⁻¹ Σw z), R = Σw(Λi⁻¹ + Λj⁻¹) + I,
//   z = Λi⁻¹ντ + Λj⁻¹ντ', ν = x − μ,
// and, for the bounds, the magnitudes the evaluator's rounding scales with.
struct OutputReference {
  Real mean = 0;        // μi, (10a)
  Real mean_terms = 0;  // Σ |βτ qτ|
  Real mean_magnitude = 0;  // max over τ of |log ci| + ½ ντᵀ(Σw + Λi)⁻¹ντ (the exponent's size)
  VectorL cross_cov;        // Σwz[:, i], (10d)
  VectorL cross_magnitude;  // |Σw| |(Σw + Λi)⁻¹| Σ |βτ qτ| |ντ|: the scale of its rounding
  Real condition = 0;       // κ₂(Σw + Λi)
};
struct PairReference {
  Real sum = 0;        // sum(Qii ∘ Wi) or βiᵀQijβj
  Real terms = 0;      // Σ |Qij(τ, τ')| |weight(τ, τ')|
  Real magnitude = 0;  // max over (τ, τ') of X, the bound's exponent magnitude
  Real condition = 0;  // κ₂(M), M = Λij^{1/2} Σw Λij^{1/2} + I
};
struct Reference {
  std::vector<OutputReference> outputs;
  std::vector<std::vector<PairReference>> pairs;  // [i][j], j ≥ i
  MatrixL cov;                                    // Σz
};

Real condition_number(const MatrixL& spd) {
  const Eigen::SelfAdjointEigenSolver<MatrixL> es(spd);
  return es.eigenvalues().maxCoeff() / es.eigenvalues().minCoeff();
}

Reference reference_moments(const GpModel& model, const VectorXd& mean, const MatrixXd& cov) {
  const Index nz = model.output_dim(), dim = model.input_dim();
  const MatrixL sigma = cov.cast<Real>();
  const MatrixL identity = MatrixL::Identity(dim, dim);
  auto inv_lambda = [&](Index i) {
    const VectorL ell = model.output(i).hyperparameters().lengthscales.cast<Real>();
    return VectorL(ell.cwiseProduct(ell).cwiseInverse());
  };
  auto nu = [&](Index i) {  // N × D
    return MatrixL((model.output(i).inputs().rowwise() - mean.transpose()).cast<Real>());
  };
  auto sigma2 = [&](Index i) { return Real(model.output(i).hyperparameters().signal_variance()); };
  Reference ref;
  for (Index i = 0; i < nz; ++i) {
    const GpOutput& o = model.output(i);
    const VectorL il = inv_lambda(i);
    const MatrixL v = nu(i);
    const VectorL beta = o.beta().cast<Real>();
    const MatrixL cpl = sigma + MatrixL(il.cwiseInverse().asDiagonal());  // Σw + Λi
    const MatrixL cpl_inv = cpl.inverse();
    const Real det = (sigma * MatrixL(il.asDiagonal()) + identity).determinant();
    const Real log_c = std::log(sigma2(i)) - Real(0.5) * std::log(det);
    OutputReference r;
    VectorL weighted_nu = VectorL::Zero(dim), abs_weighted_nu = VectorL::Zero(dim);
    for (Index t = 0; t < v.rows(); ++t) {
      const VectorL x = v.row(t).transpose();
      const Real quad = Real(0.5) * x.dot(cpl_inv * x);
      const Real bq = beta[t] * std::exp(log_c - quad);
      r.mean += bq;
      r.mean_terms += std::abs(bq);
      r.mean_magnitude = std::max(r.mean_magnitude, std::abs(log_c) + quad);
      weighted_nu += bq * x;
      abs_weighted_nu += std::abs(bq) * x.cwiseAbs();
    }
    r.cross_cov = sigma * (cpl_inv * weighted_nu);
    r.cross_magnitude = sigma.cwiseAbs() * (cpl_inv.cwiseAbs() * abs_weighted_nu);
    r.condition = condition_number(cpl);
    ref.outputs.push_back(r);
  }
  ref.pairs.resize(std::size_t(nz));
  ref.cov = MatrixL::Zero(nz, nz);
  for (Index i = 0; i < nz; ++i)
    for (Index j = i; j < nz; ++j) {
      const VectorL li = inv_lambda(i), lj = inv_lambda(j);
      const MatrixL vi = nu(i), vj = nu(j);
      const MatrixL r_mat = sigma * MatrixL((li + lj).asDiagonal()) + identity;
      const MatrixL r_inv_sigma = r_mat.inverse() * sigma;  // symmetric
      const Real log_c =
          std::log(sigma2(i) * sigma2(j)) - Real(0.5) * std::log(r_mat.determinant());
      // The evaluator's split of the exponent: log c + ½ντᵀAντ + ½ντ'ᵀBντ' + ντᵀHντ'.
      const MatrixL h = li.asDiagonal() * r_inv_sigma * lj.asDiagonal();
      const MatrixL a =
          MatrixL(li.asDiagonal() * r_inv_sigma * li.asDiagonal()) - MatrixL(li.asDiagonal());
      const MatrixL b =
          MatrixL(lj.asDiagonal() * r_inv_sigma * lj.asDiagonal()) - MatrixL(lj.asDiagonal());
      const VectorL sqrt_d = (li + lj).cwiseSqrt();
      const MatrixL m_mat = sqrt_d.asDiagonal() * sigma * sqrt_d.asDiagonal() + identity;
      const GpOutput& oi = model.output(i);
      const GpOutput& oj = model.output(j);
      const MatrixL w = (oi.gram_inverse() - oi.beta() * oi.beta().transpose()).cast<Real>();
      PairReference p;
      p.condition = condition_number(m_mat);
      for (Index c = 0; c < vj.rows(); ++c) {
        const VectorL xc = vj.row(c).transpose();
        const Real abs_half_bc = Real(0.5) * xc.cwiseAbs().dot(b.cwiseAbs() * xc.cwiseAbs());
        const VectorL abs_hx = h.cwiseAbs() * xc.cwiseAbs();
        for (Index r = 0; r < vi.rows(); ++r) {
          const VectorL xr = vi.row(r).transpose();
          const VectorL z = li.cwiseProduct(xr) + lj.cwiseProduct(xc);
          const Real exponent =
              log_c + Real(0.5) * z.dot(r_inv_sigma * z) -
              Real(0.5) * (xr.dot(li.cwiseProduct(xr)) + xc.dot(lj.cwiseProduct(xc)));
          const Real q = std::exp(exponent);
          const Real weight = i == j ? w(r, c) : Real(oi.beta()[r] * oj.beta()[c]);
          p.sum += q * weight;
          p.terms += q * std::abs(weight);
          const Real x = std::abs(log_c) +
                         Real(0.5) * xr.cwiseAbs().dot(a.cwiseAbs() * xr.cwiseAbs()) + abs_half_bc +
                         xr.cwiseAbs().dot(abs_hx);
          p.magnitude = std::max(p.magnitude, x);
        }
      }
      ref.pairs[std::size_t(i)].push_back(p);
      const Real mm = ref.outputs[std::size_t(i)].mean * ref.outputs[std::size_t(j)].mean;
      if (i == j)
        ref.cov(i, i) = sigma2(i) - mm - p.sum;
      else
        ref.cov(i, j) = ref.cov(j, i) = p.sum - mm;
    }
  return ref;
}

// ---------------------------------------------------------------------------------------------
// The bound (docs/performance.md). On one path, from the double forms the paths share (the
// self and cross forms, log c, ζ):
//   pair sum:  |ŝ − s̃| ≤ (γ_{2D+3} X + 2.2ε + γ_{Ni+Nj+1}) Σ|q||w|
//   mean:      |μ̂ − μ̃| ≤ (2.2ε + γ_{N+1} + (γ_{2D+3} + γ_{4D} κ₂(Σw + Λ)) Y) Σ|βq|   (each
//              path solves its own whitened norms ½‖L⁻¹ζ‖² from the shared factor L)
// and from the shared forms to the exact ones, whose Cholesky solves and factorisations carry
// ≲ γ_{4D} κ₂ of relative error: + γ_{4D} κ₂(M) X Σ|q||w|. Two paths differ by at most the sum
// of their bounds.
struct Tolerances {
  MatrixXd cov;
  VectorXd mean;
  MatrixXd cross_cov;
};

Tolerances tolerances(const Reference& ref, const GpModel& model, bool against_reference) {
  const Index nz = model.output_dim(), dim = model.input_dim();
  const double d = double(dim);
  Tolerances t{MatrixXd::Zero(nz, nz), VectorXd::Zero(nz), MatrixXd::Zero(dim, nz)};
  for (Index i = 0; i < nz; ++i) {
    const OutputReference& o = ref.outputs[std::size_t(i)];
    const double n = double(model.output(i).size());
    const double kappa = double(o.condition);
    // The exp and the sum of (10a), and the exponent: each path whitens ζ itself (the SIMD
    // paths in rows, the baseline by Eigen's triangular solve) from the shared factor.
    double rel = kExpError + gamma(n + 1) +
                 (gamma(2 * d + 3) + gamma(4 * d) * kappa) * double(o.mean_magnitude);
    if (!against_reference) rel *= 2;  // two paths: the sum of their bounds
    t.mean[i] = rel * double(o.mean_terms);
    // (10d): the same relative error on every βq, carried through (Σw + Λi)⁻¹ and Σw, plus
    // the rounding of the sum (depth N) and of the solve and product (depth D, κ₂ amplified).
    const double own = gamma(n + 4 * d + 2) * kappa * (against_reference ? 1 : 2);
    t.cross_cov.col(i) = (rel + own) * o.cross_magnitude.cast<double>();
  }
  for (Index i = 0; i < nz; ++i)
    for (Index j = i; j < nz; ++j) {
      const PairReference& p = ref.pairs[std::size_t(i)][std::size_t(j - i)];
      const double ni = double(model.output(i).size()), nj = double(model.output(j).size());
      double rel = gamma(2 * d + 3) * double(p.magnitude) + kExpError + gamma(ni + nj + 1);
      if (against_reference)
        rel += gamma(4 * d) * double(p.condition) * double(p.magnitude);
      else
        rel *= 2;
      const double mu_i = double(std::abs(ref.outputs[std::size_t(i)].mean));
      const double mu_j = double(std::abs(ref.outputs[std::size_t(j)].mean));
      // Σz,ij = s − μiμj (Σz,ii = σ² − μi² − s): the sum's bound, the means' through the
      // product, and the two subtractions.
      const double sigma2 = i == j ? model.output(i).hyperparameters().signal_variance() : 0;
      const double tol =
          rel * double(p.terms) + mu_i * t.mean[j] + mu_j * t.mean[i] +
          gamma(2) * (sigma2 + mu_i * mu_j + double(std::abs(p.sum))) * (against_reference ? 1 : 2);
      t.cov(i, j) = t.cov(j, i) = tol;
    }
  return t;
}

struct Case {
  const char* name;
  Index dim;
  std::vector<Index> sizes;
  unsigned seed;
};

// QArm-sized, and sizes that leave every tail of the 4- and 8-lane tiles (N mod 8 = 1..7, a
// single point) at two dimensions above small_dim_max and two at or below it (where the
// baseline path takes the flat layout, the SIMD paths the same tiles).
const std::vector<Case> kCases = {{"qarm", 10, {200, 30, 100}, 2023},
                                  {"tails", 5, {37, 1, 13, 6}, 5},
                                  {"tails_d7", 7, {11, 19, 3}, 7},
                                  {"vanderpol_d1", 1, {30, 1, 13}, 11},
                                  {"tails_d3", 3, {6, 37, 19}, 13}};

Moments evaluate(const GpModel& model, SimdPath path, const VectorXd& mu, const MatrixXd& cov) {
  MomentEvaluator ev(model);
  ev.set_simd_path(path);
  Moments out = ev.make_result();
  EXPECT_EQ(ev.evaluate(MomentMethod::exact, mu, cov, out), MomentStatus::success)
      << to_string(path);
  return out;
}

void expect_within(const Moments& a, const MatrixXd& b_cov, const VectorXd& b_mean,
                   const MatrixXd& b_cross, const Tolerances& tol, const std::string& what) {
  for (Index i = 0; i < a.mean.size(); ++i) {
    EXPECT_NEAR(a.mean[i], b_mean[i], tol.mean[i]) << what << " mean " << i;
    for (Index d = 0; d < a.cross_cov.rows(); ++d)
      EXPECT_NEAR(a.cross_cov(d, i), b_cross(d, i), tol.cross_cov(d, i))
          << what << " cross_cov " << d << "," << i;
    for (Index j = 0; j < a.mean.size(); ++j)
      EXPECT_NEAR(a.cov(i, j), b_cov(i, j), tol.cov(i, j)) << what << " cov " << i << "," << j;
  }
}

TEST(SimdPaths, AgreeWithALongDoubleReferenceWithinTheRoundingBound) {
  for (const Case& c : kCases) {
    std::mt19937_64 rng(c.seed);
    const GpModel model = random_gp_model(rng, c.dim, c.sizes);
    const VectorXd mu = random_vector(rng, c.dim, 1.0);
    const MatrixXd cov = random_covariance(rng, c.dim, c.dim, 0.3);
    const Reference ref = reference_moments(model, mu, cov);
    const Tolerances tol = tolerances(ref, model, /*against_reference=*/true);
    // The clean-up of Σz (symmetrisation, eigenvalue clipping) must not act: Σz is PD.
    ASSERT_GT(Eigen::SelfAdjointEigenSolver<MatrixL>(ref.cov).eigenvalues().minCoeff(),
              Real(100 * tol.cov.maxCoeff()))
        << c.name;
    VectorXd ref_mean(model.output_dim());
    MatrixXd ref_cross(c.dim, model.output_dim());
    for (Index i = 0; i < model.output_dim(); ++i) {
      ref_mean[i] = double(ref.outputs[std::size_t(i)].mean);
      ref_cross.col(i) = ref.outputs[std::size_t(i)].cross_cov.cast<double>();
    }
    for (SimdPath path : kPaths) {
      if (!simd_path_supported(path)) continue;
      expect_within(evaluate(model, path, mu, cov), ref.cov.cast<double>(), ref_mean, ref_cross,
                    tol, std::string(c.name) + " " + to_string(path));
    }
  }
}

TEST(SimdPaths, MatchTheBaselineWithinTheRoundingBound) {
  for (const Case& c : kCases) {
    std::mt19937_64 rng(c.seed + 100);
    const GpModel model = random_gp_model(rng, c.dim, c.sizes);
    const VectorXd mu = random_vector(rng, c.dim, 1.0);
    const MatrixXd cov = random_covariance(rng, c.dim, c.dim, 0.3);
    const Tolerances tol = tolerances(reference_moments(model, mu, cov), model, false);
    const Moments base = evaluate(model, SimdPath::baseline, mu, cov);
    for (SimdPath path : {SimdPath::avx2, SimdPath::avx512}) {
      if (!simd_path_supported(path)) continue;
      const Moments out = evaluate(model, path, mu, cov);
      expect_within(out, base.cov, base.mean, base.cross_cov, tol,
                    std::string(c.name) + " " + to_string(path));
      // Different kernels: equal to the last bit would mean the path was not taken.
      if (c.dim == 10) {
        EXPECT_NE(out.cov, base.cov) << to_string(path);
      }
    }
  }
}

// The two paths of the exact moments on their own, before the evaluator's clean-up of Σz: the
// fast path at every SimdPath (its flat layout at D ≤ small_dim_max on the baseline, its
// chunks above, its tiles on AVX2 and AVX-512) against the reference path, which shares only
// the formula's steps (Eigen's exponentials and triangular solves, GEMM panels).
TEST(ExactMomentPaths, TheFastPathMatchesTheReferencePathWithinTheRoundingBound) {
  static_assert(std::is_same_v<detail::ExactMomentsTpl<double>, detail::FastExactMoments>);
  for (const Case& c : kCases) {
    std::mt19937_64 rng(c.seed + 200);
    const GpModel model = random_gp_model(rng, c.dim, c.sizes);
    const VectorXd mu = random_vector(rng, c.dim, 1.0);
    const MatrixXd cov = random_covariance(rng, c.dim, c.dim, 0.3);
    const Tolerances tol = tolerances(reference_moments(model, mu, cov), model, false);
    detail::ReferenceExactMomentsTpl<double> reference(model);
    Moments expected(c.dim, model.output_dim());
    ASSERT_EQ(reference.evaluate(mu, cov, expected), MomentStatus::success) << c.name;
    for (SimdPath path : kPaths) {
      if (!simd_path_supported(path)) continue;
      detail::FastExactMoments fast(model);
      fast.set_path(path);
      Moments out(c.dim, model.output_dim());
      ASSERT_EQ(fast.evaluate(mu, cov, out), MomentStatus::success) << c.name;
      expect_within(out, expected.cov, expected.mean, expected.cross_cov, tol,
                    std::string(c.name) + " " + to_string(path));
      EXPECT_NE(out.cov, expected.cov) << c.name << " " << to_string(path)
                                       << ": equal to the last bit, the fast path was not taken";
    }
  }
}

TEST(SimdPaths, EveryPathEvaluatesWithoutAllocating) {
  std::mt19937_64 rng(71);
  const GpModel model = random_gp_model(rng, 10, {200, 30, 100});
  const VectorXd mu = random_vector(rng, 10, 1.0);
  const MatrixXd cov = random_covariance(rng, 10, 10, 0.3);
  for (SimdPath path : kPaths) {
    if (!simd_path_supported(path)) continue;
    MomentEvaluator ev(model);
    ev.set_simd_path(path);
    EXPECT_EQ(ev.simd_path(), path);
    Moments out = ev.make_result();
    ev.evaluate(MomentMethod::exact, mu, cov, out);  // warm-up
    const long n =
        test::allocations_during([&] { ev.evaluate(MomentMethod::exact, mu, cov, out); });
    EXPECT_EQ(n, 0) << to_string(path);
  }
}

TEST(SimdPaths, DefaultIsTheWidestAndAnUnsupportedPathThrows) {
  std::mt19937_64 rng(3);
  const GpModel model = random_gp_model(rng, 6, {10});
  MomentEvaluator ev(model);
  EXPECT_EQ(ev.simd_path(), widest_simd_path());
  EXPECT_TRUE(simd_path_supported(SimdPath::baseline));
  for (SimdPath path : kPaths) {
    if (simd_path_supported(path)) {
      EXPECT_NO_THROW(ev.set_simd_path(path));
    } else {
      EXPECT_THROW(ev.set_simd_path(path), std::invalid_argument) << to_string(path);
    }
  }
}

}  // namespace
}  // namespace gpmpc

// Sparse (inducing-point) GP training: the VFE bound and the FITC likelihood against a dense
// long-double implementation, their gradients against central differences, the limit U = X
// against the full GP, the posterior against its dense formulas, training, and refusals.
//
// Tolerances. The sparse code computes in double through Cholesky factors of Kuu + jitter and
// B; by the standard backward-error bounds (Higham, Thm. 10.3 and §3.1) a Cholesky
// factorisation of an M × M matrix perturbs it by about (M + 1)ε relative, which the solves
// amplify by the matrix's condition number, and a sum of N terms is exact to Nε of the sum of
// their magnitudes. So a result whose terms have magnitude S is exact to
// ε·S·((M + 1)(cond(Kuu + jitter) + cond(B)) + N) (rounding_bound()). The dense reference is
// long double, exact to that bound with ε of long double, which is negligible beside it.
#include "gpmpc/gp/sparse_training.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>
#include <ostream>
#include <random>
#include <string>

#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/gp_output.hpp"
#include "gpmpc/gp/training.hpp"

namespace gpmpc {

// The parameter's name in the test names gtest prints (found by argument-dependent lookup).
void PrintTo(SparseApproximation a, std::ostream* os) { *os << to_string(a); }

namespace {

using LongMatrix = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
using LongVector = Eigen::Matrix<long double, Eigen::Dynamic, 1>;

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr long double kLongPi = 3.141592653589793238462643383279502884L;

RowMatrixX<double> uniform_points(Index n, Index d, double half_width, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-half_width, half_width);
  RowMatrixX<double> x(n, d);
  for (Index i = 0; i < n; ++i)
    for (Index k = 0; k < d; ++k) x(i, k) = uniform(rng);
  return x;
}

// A smooth function of the first two inputs plus Gaussian noise.
VectorXd noisy_targets(const RowMatrixX<double>& x, double noise, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal(0, noise);
  VectorXd y(x.rows());
  for (Index i = 0; i < x.rows(); ++i)
    y[i] = std::sin(1.3 * x(i, 0)) + 0.5 * std::cos(x(i, 1)) * x(i, 0) + normal(rng);
  return y;
}

// κ(aᵢ, bⱼ) = σg² exp(−½‖(aᵢ − bⱼ)/ℓ‖²) in long double, at log-parameters t = (log σg,
// log ℓ, log σv).
LongMatrix kernel_matrix(const LongMatrix& a, const LongMatrix& b, const LongVector& t) {
  const long double sf2 = std::exp(2 * t[0]);
  LongMatrix k(a.rows(), b.rows());
  for (Index i = 0; i < a.rows(); ++i)
    for (Index j = 0; j < b.rows(); ++j) {
      long double sq = 0;
      for (Index d = 0; d < a.cols(); ++d) {
        const long double r = (a(i, d) - b(j, d)) / std::exp(t[1 + d]);
        sq += r * r;
      }
      k(i, j) = sf2 * std::exp(-0.5L * sq);
    }
  return k;
}

LongVector long_log_params(const SeArdHyperparameters& h) {
  LongVector t(h.input_dim() + 2);
  t[0] = std::log((long double)h.signal_std);
  for (Index d = 0; d < h.input_dim(); ++d) t[1 + d] = std::log((long double)h.lengthscales[d]);
  t[h.input_dim() + 1] = std::log((long double)h.noise_std);
  return t;
}

LongMatrix kernel_matrix(const RowMatrixX<double>& a, const RowMatrixX<double>& b,
                         const SeArdHyperparameters& h) {
  return kernel_matrix(a.cast<long double>(), b.cast<long double>(), long_log_params(h));
}

// The sparse model written out densely, with explicit N × N matrices, in long double.
struct DenseSparse {
  LongMatrix kuu, kuf, qff, cov;  // Kuu + jitter, Kuf, Qff, C = Qff + Λ
  LongVector lambda;              // diagonal of Λ
  long double objective = 0;
  long double magnitude = 0;  // Σ of the magnitudes of the objective's terms
  double cond_kuu = 0, cond_b = 0;
};

double condition_number(const LongMatrix& a) {
  const Eigen::SelfAdjointEigenSolver<MatrixXd> eigen(a.cast<double>());
  return eigen.eigenvalues().maxCoeff() / eigen.eigenvalues().minCoeff();
}

// At inducing inputs u and log-parameters t, both long double so that a finite-difference
// step in them is exact.
DenseSparse dense_sparse(const RowMatrixX<double>& x, const VectorXd& y, const LongMatrix& u,
                         const LongVector& t, SparseApproximation approximation) {
  const Index n = x.rows(), dim = x.cols();
  const long double sf2 = std::exp(2 * t[0]), sn2 = std::exp(2 * t[dim + 1]);
  DenseSparse d;
  d.kuu = kernel_matrix(u, u, t);
  d.kuu.diagonal().array() += (long double)kInducingJitter * sf2;
  d.kuf = kernel_matrix(u, x.cast<long double>(), t);
  d.qff = d.kuf.transpose() * d.kuu.llt().solve(d.kuf);
  const LongVector diff = LongVector::Constant(n, sf2) - d.qff.diagonal();
  d.lambda = LongVector::Constant(n, sn2);
  if (approximation == SparseApproximation::fitc) d.lambda += diff;
  d.cov = d.qff;
  d.cov.diagonal() += d.lambda;
  const Eigen::LLT<LongMatrix> llt(d.cov);
  const LongVector yl = y.cast<long double>();
  const long double fit = yl.dot(llt.solve(yl));
  const long double log_det = 2 * llt.matrixLLT().diagonal().array().log().sum();
  const long double constant = 0.5L * n * std::log(2 * kLongPi);
  d.objective = -0.5L * fit - 0.5L * log_det - constant;
  d.magnitude =
      0.5L * (yl.array().square() / d.lambda.array()).sum() + 0.5L * std::abs(log_det) + constant;
  if (approximation == SparseApproximation::vfe) {
    d.objective -= diff.sum() / (2 * sn2);
    d.magnitude += std::abs(diff.sum()) / (2 * sn2);
  }
  d.cond_kuu = condition_number(d.kuu);
  LongMatrix b = d.kuu.llt().matrixL().solve(d.kuf);  // V
  b = LongMatrix::Identity(u.rows(), u.rows()) +
      b * d.lambda.cwiseInverse().asDiagonal() * b.transpose();
  d.cond_b = condition_number(b);
  return d;
}

DenseSparse dense_sparse(const RowMatrixX<double>& x, const VectorXd& y,
                         const RowMatrixX<double>& u, const SeArdHyperparameters& h,
                         SparseApproximation approximation) {
  return dense_sparse(x, y, u.cast<long double>(), long_log_params(h), approximation);
}

double rounding_bound(const DenseSparse& d, Index n, Index m) {
  return kEps * double(d.magnitude) * (double(m + 1) * (d.cond_kuu + d.cond_b) + double(n));
}

struct Problem {
  RowMatrixX<double> x, u;
  VectorXd y;
  SeArdHyperparameters hyper;
};

Problem small_problem() {
  Problem p;
  p.x = uniform_points(150, 2, 3.0, 11);
  p.y = noisy_targets(p.x, 0.2, 12);
  p.u = uniform_points(14, 2, 3.0, 13);
  p.hyper = {1.1, (VectorXd(2) << 0.9, 1.6).finished(), 0.25};
  return p;
}

class BothApproximations : public ::testing::TestWithParam<SparseApproximation> {};
INSTANTIATE_TEST_SUITE_P(Sparse, BothApproximations,
                         ::testing::Values(SparseApproximation::vfe, SparseApproximation::fitc),
                         [](const auto& info) { return std::string(to_string(info.param)); });

TEST_P(BothApproximations, ObjectiveMatchesTheDenseFormula) {
  const Problem p = small_problem();
  const DenseSparse dense = dense_sparse(p.x, p.y, p.u, p.hyper, GetParam());
  const double f = sparse_log_likelihood(p.x, p.y, p.u, p.hyper, GetParam());
  const double bound = rounding_bound(dense, p.x.rows(), p.u.rows());
  EXPECT_NEAR(f, double(dense.objective), bound)
      << "error " << std::abs(f - double(dense.objective)) << ", cond(Kuu) " << dense.cond_kuu;
}

// The VFE bound is below the exact log marginal likelihood (it is a lower bound), FITC's is
// not bound to be.
TEST(SparseLogLikelihood, VfeIsALowerBound) {
  const Problem p = small_problem();
  EXPECT_LT(sparse_log_likelihood(p.x, p.y, p.u, p.hyper, SparseApproximation::vfe),
            log_marginal_likelihood(p.x, p.y, p.hyper));
}

// The largest factor that differentiating a log kernel entry puts on it: 2 for log σg and log
// σv, ((u − x)/ℓ)² for log ℓ, |u − x|/ℓ² for U, over every pair of the inducing inputs with
// the inputs and with each other. The gradient's terms are the objective's times at most this.
double derivative_factor(const Problem& p) {
  double factor = 2;
  const auto pairs = [&](const RowMatrixX<double>& a) {
    for (Index i = 0; i < a.rows(); ++i)
      for (Index m = 0; m < p.u.rows(); ++m)
        for (Index d = 0; d < a.cols(); ++d) {
          const double diff = std::abs(a(i, d) - p.u(m, d)), l = p.hyper.lengthscales[d];
          factor = std::max({factor, diff * diff / (l * l), diff / (l * l)});
        }
  };
  pairs(p.x);
  pairs(p.u);
  return factor;
}

// The analytic gradient's own rounding: the objective's bound times the derivative factor.
double gradient_rounding(const Problem& p, SparseApproximation a) {
  return rounding_bound(dense_sparse(p.x, p.y, p.u, p.hyper, a), p.x.rows(), p.u.rows()) *
         derivative_factor(p);
}

// Central differences of the dense long-double objective f along one parameter, and the bound
// of their error against the exact derivative: the truncation h²|f'''|/6, with f''' estimated
// by the five-point difference (f(2H) − 2f(H) + 2f(−H) − f(−2H))/(2H³) at H = 100h (its own
// relative error, of order (H/scale)², is covered by the factor 2), plus the long-double
// rounding of the two values, ε_L·S/h. In long double the rounding is negligible, so the step
// can be small.
template <typename F>
double central_difference(const F& f, double magnitude, double* tolerance) {
  const long double h = 1e-6L, big = 100 * h;
  const long double third =
      (f(2 * big) - 2 * f(big) + 2 * f(-big) - f(-2 * big)) / (2 * big * big * big);
  const long double rounding = std::numeric_limits<long double>::epsilon() * magnitude / h;
  *tolerance = double(2 * (h * h * std::abs(third) / 6 + rounding));
  return double((f(h) - f(-h)) / (2 * h));
}

TEST_P(BothApproximations, HyperparameterGradientMatchesCentralDifferences) {
  const Problem p = small_problem();
  const SparseApproximation a = GetParam();
  VectorXd grad;
  sparse_log_likelihood(p.x, p.y, p.u, p.hyper, a, &grad);
  ASSERT_EQ(grad.size(), 4);
  const double magnitude = double(dense_sparse(p.x, p.y, p.u, p.hyper, a).magnitude);
  const double rounding = gradient_rounding(p, a);
  for (Index j = 0; j < grad.size(); ++j) {
    const auto f = [&](long double step) {
      LongVector tj = long_log_params(p.hyper);
      tj[j] += step;
      return dense_sparse(p.x, p.y, p.u.cast<long double>(), tj, a).objective;
    };
    double tolerance = 0;
    const double fd = central_difference(f, magnitude, &tolerance);
    EXPECT_NEAR(grad[j], fd, tolerance + rounding) << "log-parameter " << j;
  }
}

TEST_P(BothApproximations, InducingGradientMatchesCentralDifferences) {
  const Problem p = small_problem();
  const SparseApproximation a = GetParam();
  RowMatrixX<double> grad;
  VectorXd hyper_grad;
  sparse_log_likelihood(p.x, p.y, p.u, p.hyper, a, &hyper_grad, &grad);
  ASSERT_EQ(grad.rows(), p.u.rows());
  ASSERT_EQ(grad.cols(), p.u.cols());
  // Only the inducing gradient requested: the same values.
  RowMatrixX<double> alone;
  sparse_log_likelihood(p.x, p.y, p.u, p.hyper, a, nullptr, &alone);
  EXPECT_EQ(alone, grad);
  const double magnitude = double(dense_sparse(p.x, p.y, p.u, p.hyper, a).magnitude);
  const double rounding = gradient_rounding(p, a);
  for (Index m = 0; m < p.u.rows(); ++m)
    for (Index d = 0; d < p.u.cols(); ++d) {
      const auto f = [&](long double step) {
        LongMatrix u = p.u.cast<long double>();
        u(m, d) += step;
        return dense_sparse(p.x, p.y, u, long_log_params(p.hyper), a).objective;
      };
      double tolerance = 0;
      const double fd = central_difference(f, magnitude, &tolerance);
      EXPECT_NEAR(grad(m, d), fd, tolerance + rounding)
          << "inducing input " << m << ", dimension " << d;
    }
}

// U = X on a grid whose spacing is large beside the lengthscales, so that the smallest
// eigenvalue μ of K (the Gram matrix of X without noise) is far above the jitter j = εσg².
// With Kuu = K + jI the models differ from the full GP by first-order terms in j that are
// bounded below; each test allows that bound plus rounding.
struct GridProblem {
  RowMatrixX<double> x;
  VectorXd y;
  SeArdHyperparameters hyper{1.3, (VectorXd(2) << 0.45, 0.6).finished(), 0.3};
  double smallest_eigenvalue = 0, largest_eigenvalue = 0;
};

GridProblem grid_problem() {
  GridProblem g;
  const Index side = 6;
  g.x.resize(side * side, 2);
  for (Index i = 0; i < side; ++i)
    for (Index k = 0; k < side; ++k) g.x.row(i * side + k) << -2.5 + double(i), -2.5 + double(k);
  g.y = noisy_targets(g.x, 0.3, 21);
  const Eigen::SelfAdjointEigenSolver<MatrixXd> eigen(
      kernel_matrix(g.x, g.x, g.hyper).cast<double>());
  g.smallest_eigenvalue = eigen.eigenvalues().minCoeff();
  g.largest_eigenvalue = eigen.eigenvalues().maxCoeff();
  return g;
}

// How many times the jitter's perturbation of the covariance C = Qff + Λ: Qff = K(K + jI)⁻¹K
// is K − jE with 0 ⪯ E ⪯ I, and FITC's Λ adds diag(Kff − Qff) ∈ [0, j] on top.
double perturbation_multiple(SparseApproximation a) {
  return a == SparseApproximation::fitc ? 2.0 : 1.0;
}

TEST_P(BothApproximations, WithEveryPointInducingEqualsTheFullLikelihood) {
  const GridProblem g = grid_problem();
  const SparseApproximation a = GetParam();
  const Index n = g.x.rows();
  const double sn2 = g.hyper.noise_variance(), j = kInducingJitter * g.hyper.signal_variance();
  // |δ log N| ≤ ½‖δC‖ (tr C⁻¹ + ‖C⁻¹y‖²) with ‖δC‖ ≤ c·j, tr C⁻¹ ≤ N/σv², ‖C⁻¹y‖ ≤ ‖y‖/σv²;
  // VFE's trace term is tr(K − Qff)/(2σv²) ≤ N j/(2σv²).
  double jitter_bound =
      0.5 * perturbation_multiple(a) * j * (double(n) / sn2 + g.y.squaredNorm() / (sn2 * sn2));
  if (a == SparseApproximation::vfe) jitter_bound += double(n) * j / (2 * sn2);
  const double rounding = rounding_bound(dense_sparse(g.x, g.y, g.x, g.hyper, a), n, n);
  const double sparse = sparse_log_likelihood(g.x, g.y, g.x, g.hyper, a);
  const double full = log_marginal_likelihood(g.x, g.y, g.hyper);
  EXPECT_NEAR(sparse, full, jitter_bound + rounding);
}

TEST_P(BothApproximations, WithEveryPointInducingThePosteriorIsTheFullGp) {
  const GridProblem g = grid_problem();
  const SparseApproximation a = GetParam();
  const SparsePosterior sparse = sparse_posterior(g.x, g.y, g.x, g.hyper, a);
  const GpOutput full(g.hyper, g.x, g.y);
  const double sn2 = g.hyper.noise_variance(), j = kInducingJitter * g.hyper.signal_variance();
  const double c = perturbation_multiple(a);
  const double cond = g.largest_eigenvalue / g.smallest_eigenvalue;
  const RowMatrixX<double> tests = uniform_points(50, 2, 3.0, 22);
  const LongMatrix k_all = kernel_matrix(g.x, tests, g.hyper);
  const auto lu = kernel_matrix(g.x, g.x, g.hyper).llt();
  for (Index t = 0; t < tests.rows(); ++t) {
    const VectorXd w = tests.row(t).transpose();
    const double k_norm = double(k_all.col(t).norm());
    const double a_norm = double(lu.solve(k_all.col(t)).norm());  // ‖K⁻¹k(w)‖
    // With P = (K + jI)⁻¹K = I − jE', μ = k(w)ᵀ P C⁻¹ y and σ² = κ − k(w)ᵀ P C⁻¹ Pᵀ k(w) (the
    // full GP: P = I): |δμ| ≤ j‖y‖(‖K⁻¹k‖/σv² + c‖k‖/σv⁴) and
    // |δσ²| ≤ j(2‖K⁻¹k‖‖k‖/σv² + c‖k‖²/σv⁴); rounding: cond(K)·(N + 1)ε of the magnitudes.
    const double mean_bound = j * g.y.norm() * (a_norm / sn2 + c * k_norm / (sn2 * sn2)) +
                              kEps * double(g.x.rows() + 1) * cond * k_norm * g.y.norm() / sn2;
    const double variance_bound =
        j * (2 * a_norm * k_norm / sn2 + c * k_norm * k_norm / (sn2 * sn2)) +
        kEps * double(g.x.rows() + 1) * cond * k_norm * k_norm / sn2;
    EXPECT_NEAR(sparse.predict_mean(w), full.mean(w), mean_bound) << "test point " << t;
    EXPECT_NEAR(sparse.predict_variance(w), full.variance(w), variance_bound) << "test point " << t;
    EXPECT_NEAR(sparse.predict_variance(w, Noise::include), full.variance(w, Noise::include),
                variance_bound);
  }
}

TEST_P(BothApproximations, PosteriorMatchesTheDenseFormulas) {
  const Problem p = small_problem();
  const SparseApproximation a = GetParam();
  const SparsePosterior post = sparse_posterior(p.x, p.y, p.u, p.hyper, a);
  const DenseSparse dense = dense_sparse(p.x, p.y, p.u, p.hyper, a);
  const Index m = p.u.rows();
  // Σ = (Kuu + Kuf Λ⁻¹ Kfu)⁻¹, β = Σ Kuf Λ⁻¹ y, Q = Kuu⁻¹ − Σ, all by explicit inverses.
  const LongMatrix sigma =
      (dense.kuu + dense.kuf * dense.lambda.cwiseInverse().asDiagonal() * dense.kuf.transpose())
          .inverse();
  const LongVector beta =
      sigma * dense.kuf * (p.y.cast<long double>().array() / dense.lambda.array()).matrix();
  const LongMatrix q = dense.kuu.inverse() - sigma;
  // Relative to their magnitudes: cond(Kuu + jitter)·(M + 1)ε (the solves with L_uu), and as
  // much again through B.
  const double relative = kEps * double(m + 1) * (dense.cond_kuu + dense.cond_b);
  EXPECT_LE((post.beta - beta.cast<double>()).norm(), relative * double(beta.norm()));
  EXPECT_LE((post.variance_weight - q.cast<double>()).norm(), relative * double(q.norm()));
  EXPECT_EQ(post.variance_weight, post.variance_weight.transpose());
  // The factors are what they say.
  EXPECT_LE((post.chol_inducing * post.chol_inducing.transpose() - dense.kuu.cast<double>()).norm(),
            kEps * double(m + 1) * double(dense.kuu.norm()));
  const MatrixXd v =
      post.chol_inducing.triangularView<Eigen::Lower>().solve(dense.kuf.cast<double>());
  const MatrixXd b = MatrixXd::Identity(m, m) +
                     v * dense.lambda.cast<double>().cwiseInverse().asDiagonal() * v.transpose();
  EXPECT_LE((post.chol_b * post.chol_b.transpose() - b).norm(),
            kEps * double(m + 1) * dense.cond_kuu * b.norm());
  EXPECT_TRUE(post.chol_inducing.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0));
  EXPECT_TRUE(post.chol_b.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0));

  const RowMatrixX<double> tests = uniform_points(40, 2, 3.5, 31);
  const LongMatrix kw = kernel_matrix(p.u, tests, p.hyper);
  const auto kuu_llt = dense.kuu.llt();
  for (Index t = 0; t < tests.rows(); ++t) {
    const VectorXd w = tests.row(t).transpose();
    const LongVector k = kw.col(t);
    const long double mean = k.dot(beta);
    const long double variance =
        (long double)p.hyper.signal_variance() - k.dot(kuu_llt.solve(k)) + k.dot(sigma * k);
    const double k_norm = double(k.norm());
    EXPECT_NEAR(post.predict_mean(w), double(mean), relative * k_norm * double(beta.norm()))
        << "test point " << t;
    EXPECT_NEAR(
        post.predict_variance(w), double(variance),
        relative * k_norm * k_norm * double(kuu_llt.solve(LongMatrix::Identity(m, m)).norm()))
        << "test point " << t;
    // The Q form of the variance agrees.
    EXPECT_NEAR(
        p.hyper.signal_variance() - k.cast<double>().dot(post.variance_weight * k.cast<double>()),
        double(variance),
        relative * k_norm * k_norm * double(kuu_llt.solve(LongMatrix::Identity(m, m)).norm()));
  }
}

// The posterior as a sparse GpOutput (the model file's inducing form, u ~ N(m, L_S L_Sᵀ)) predicts
// what the posterior predicts, and its m and S are Kuu β and L_uu B⁻¹ L_uuᵀ.
TEST_P(BothApproximations, AsAGpOutputThePosteriorPredictsTheSame) {
  const Problem p = small_problem();
  const SparseApproximation a = GetParam();
  const SparsePosterior post = sparse_posterior(p.x, p.y, p.u, p.hyper, a);
  const DenseSparse dense = dense_sparse(p.x, p.y, p.u, p.hyper, a);
  const InducingPosterior inducing = inducing_posterior(post);
  const Index m = p.u.rows();
  const MatrixXd kuu = post.chol_inducing * post.chol_inducing.transpose();
  const MatrixXd b_inverse = (post.chol_b * post.chol_b.transpose()).inverse();
  const MatrixXd s = post.chol_inducing * b_inverse * post.chol_inducing.transpose();
  const double relative = kEps * double(m + 1) * (dense.cond_kuu + dense.cond_b);
  EXPECT_LE((inducing.mean - kuu * post.beta).norm(), relative * (kuu * post.beta).norm());
  EXPECT_LE((inducing.cov_cholesky * inducing.cov_cholesky.transpose() - s).norm(),
            relative * s.norm());
  EXPECT_TRUE(
      inducing.cov_cholesky.triangularView<Eigen::StrictlyUpper>().toDenseMatrix().isZero(0));
  EXPECT_TRUE((inducing.cov_cholesky.diagonal().array() >= 0).all());
  const GpOutput output = to_gp_output(post);
  ASSERT_TRUE(output.sparse());
  // Both forms factorise Kuu + jitter and solve with it: they differ by that rounding, amplified
  // by cond(Kuu), on terms of size σg².
  const double tolerance = relative * dense.cond_kuu * p.hyper.signal_variance();
  const RowMatrixX<double> tests = uniform_points(40, 2, 3.5, 37);
  for (Index t = 0; t < tests.rows(); ++t) {
    const VectorXd w = tests.row(t).transpose();
    EXPECT_NEAR(output.mean(w), post.predict_mean(w), tolerance) << "test point " << t;
    EXPECT_NEAR(output.variance(w), post.predict_variance(w), tolerance) << "test point " << t;
  }
}

TEST(SparseApproximationNames, RoundTripAndRefuseUnknownNames) {
  for (const auto a : {SparseApproximation::vfe, SparseApproximation::fitc})
    EXPECT_EQ(parse_sparse_approximation(to_string(a)), a);
  EXPECT_STREQ(to_string(InducingInit::kmeans), "kmeans");
  EXPECT_STREQ(to_string(InducingInit::greedy_dictionary), "greedy_dictionary");
  try {
    parse_sparse_approximation("dtc");
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("unknown sparse approximation \"dtc\""), std::string::npos)
        << e.what();
  }
}

// A seeded 4-D log: f(x) = sin(x₁) + cos(x₂)·x₃/2 + exp(−x₄²) on [−2, 2]⁴ with noise 0.3, and
// noise-free held-out values.
struct Log4 {
  RowMatrixX<double> x, test_x;
  VectorXd y, test_truth;
};

VectorXd four_d_function(const RowMatrixX<double>& x) {
  VectorXd f(x.rows());
  for (Index i = 0; i < x.rows(); ++i)
    f[i] = std::sin(x(i, 0)) + std::cos(x(i, 1)) * x(i, 2) / 2 + std::exp(-x(i, 3) * x(i, 3));
  return f;
}

Log4 four_d_log(Index rows, std::uint64_t seed) {
  Log4 log;
  log.x = uniform_points(rows, 4, 2.0, seed);
  log.y = four_d_function(log.x);
  std::mt19937_64 rng(seed + 1);
  std::normal_distribution<double> normal(0, 0.3);
  for (Index i = 0; i < rows; ++i) log.y[i] += normal(rng);
  log.test_x = uniform_points(1000, 4, 2.0, seed + 2);
  log.test_truth = four_d_function(log.test_x);
  return log;
}

template <typename Predict>
double rmse(const Log4& log, const Predict& predict) {
  double sum = 0;
  for (Index i = 0; i < log.test_x.rows(); ++i) {
    const double e = predict(VectorXd(log.test_x.row(i).transpose())) - log.test_truth[i];
    sum += e * e;
  }
  return std::sqrt(sum / double(log.test_x.rows()));
}

TEST_P(BothApproximations, TrainingImprovesTheObjectiveAndBeatsADictionaryOfTheSameSize) {
  const Log4 log = four_d_log(3000, 41);
  SparseTrainingSettings settings;
  settings.inducing = 40;
  settings.approximation = GetParam();
  const SparseTrainingResult r = train_sparse_hyperparameters(log.x, log.y, settings);
  EXPECT_GT(r.log_likelihood, r.initial_log_likelihood);
  EXPECT_GT(r.evaluations, 1);
  EXPECT_EQ(r.inducing.rows(), 40);
  // The reported objective is the objective at the result (the same computation; a threaded
  // BLAS may order its sums differently between calls).
  EXPECT_DOUBLE_EQ(r.log_likelihood,
                   sparse_log_likelihood(log.x, log.y, r.inducing, r.hyperparameters, GetParam()));
  EXPECT_GE(r.hyperparameters.noise_std, r.noise_std_floor);
  EXPECT_GE(r.hyperparameters.signal_std, r.signal_std_floor);
  EXPECT_EQ(r.posterior.inducing, r.inducing);

  DictionarySettings dictionary;
  dictionary.accuracy_tolerance = 0;
  dictionary.variance_threshold = 0;
  dictionary.max_size = 40;
  const DictionarySelection chosen = select_dictionary(log.x, log.y, r.hyperparameters, dictionary);
  ASSERT_EQ(chosen.points.size(), 40u);
  RowMatrixX<double> dx(40, 4);
  VectorXd dy(40);
  for (Index k = 0; k < 40; ++k) {
    dx.row(k) = log.x.row(chosen.points[std::size_t(k)]);
    dy[k] = log.y[chosen.points[std::size_t(k)]];
  }
  const GpOutput dictionary_gp(r.hyperparameters, dx, dy);
  const double sparse_rmse =
      rmse(log, [&](const VectorXd& w) { return r.posterior.predict_mean(w); });
  const double dictionary_rmse =
      rmse(log, [&](const VectorXd& w) { return dictionary_gp.mean(w); });
  EXPECT_LT(sparse_rmse, dictionary_rmse);
  std::printf("M = 40 %s: held-out RMSE %.4f, dictionary GP of 40 points %.4f\n",
              to_string(GetParam()), sparse_rmse, dictionary_rmse);
}

TEST(SparseTraining, MovingTheInducingInputsKeepsThemInTheBoxAndImproves) {
  const Log4 log = four_d_log(800, 51);
  SparseTrainingSettings settings;
  settings.inducing = 12;
  settings.training.max_iterations = 60;
  const SparseTrainingResult fixed = train_sparse_hyperparameters(log.x, log.y, settings);
  settings.optimize_inducing = true;
  const SparseTrainingResult moved = train_sparse_hyperparameters(log.x, log.y, settings);
  EXPECT_GT(moved.log_likelihood, moved.initial_log_likelihood);
  EXPECT_GT(moved.log_likelihood, fixed.log_likelihood);
  EXPECT_NE(moved.inducing, fixed.inducing);
  for (Index d = 0; d < 4; ++d) {
    EXPECT_GE(moved.inducing.col(d).minCoeff(), log.x.col(d).minCoeff());
    EXPECT_LE(moved.inducing.col(d).maxCoeff(), log.x.col(d).maxCoeff());
  }
}

TEST(SparseTraining, GreedyInitialisationTakesRowsOfTheData) {
  const Log4 log = four_d_log(500, 61);
  SparseTrainingSettings settings;
  settings.inducing = 15;
  settings.init = InducingInit::greedy_dictionary;
  settings.training.max_iterations = 20;
  const SparseTrainingResult r = train_sparse_hyperparameters(log.x, log.y, settings);
  ASSERT_EQ(r.inducing.rows(), 15);
  for (Index k = 0; k < 15; ++k) {
    bool found = false;
    for (Index i = 0; i < log.x.rows() && !found; ++i) found = log.x.row(i) == r.inducing.row(k);
    EXPECT_TRUE(found) << "inducing input " << k;
  }
  EXPECT_GT(r.log_likelihood, r.initial_log_likelihood);
}

// The message of the std::invalid_argument that `call` throws contains `text`.
template <typename Call>
void expect_refusal(const Call& call, const std::string& text) {
  try {
    call();
    ADD_FAILURE() << "no exception; expected one saying \"" << text << "\"";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

TEST(SparseTraining, RefusesBadDataAndSettingsNamingTheProblem) {
  const RowMatrixX<double> x = uniform_points(30, 2, 2.0, 71);
  const VectorXd y = noisy_targets(x, 0.1, 72);
  SparseTrainingSettings settings;
  settings.inducing = 0;
  expect_refusal([&] { train_sparse_hyperparameters(x, y, settings); }, "must be >= 1");
  settings.inducing = 31;
  expect_refusal([&] { train_sparse_hyperparameters(x, y, settings); },
                 "inducing (M = 31) exceeds the 30 rows");
  // 30 rows, 20 distinct points.
  RowMatrixX<double> repeated = x;
  repeated.bottomRows(10) = x.topRows(10);
  settings.inducing = 25;
  expect_refusal([&] { train_sparse_hyperparameters(repeated, y, settings); },
                 "exceeds the 20 distinct input points");
  settings.inducing = 5;
  settings.kmeans_iterations = -1;
  expect_refusal([&] { train_sparse_hyperparameters(x, y, settings); }, "kmeans_iterations");
  settings.kmeans_iterations = 10;
  VectorXd y_nan = y;
  y_nan[4] = std::nan("");
  expect_refusal([&] { train_sparse_hyperparameters(x, y_nan, settings); }, "NaN or Inf");
  RowMatrixX<double> x_inf = x;
  x_inf(3, 1) = std::numeric_limits<double>::infinity();
  expect_refusal([&] { train_sparse_hyperparameters(x_inf, y, settings); }, "NaN or Inf");
  expect_refusal([&] { train_sparse_hyperparameters(x, VectorXd(y.head(29)), settings); },
                 "rows but targets has 29");
  RowMatrixX<double> constant = x;
  constant.col(1).setConstant(0.5);
  try {
    train_sparse_hyperparameters(constant, y, settings);
    ADD_FAILURE() << "no exception";
  } catch (const TrainingDataError& e) {
    EXPECT_EQ(e.column(), 1);
    EXPECT_NE(std::string(e.what()).find("is constant"), std::string::npos) << e.what();
  }
  settings.training.min_noise_ratio = 0;
  expect_refusal([&] { train_sparse_hyperparameters(x, y, settings); }, "min_noise_ratio");

  const SeArdHyperparameters h{1.0, VectorXd::Ones(2), 0.1};
  const RowMatrixX<double> u = x.topRows(5);
  const auto vfe = SparseApproximation::vfe;
  expect_refusal(
      [&] {
        sparse_log_likelihood(x, y, u, {1.0, VectorXd::Ones(2), 0.0}, vfe);
      },
      "noise_std must be > 0");
  expect_refusal([&] { sparse_log_likelihood(x, y, RowMatrixX<double>(0, 2), h, vfe); },
                 "no inducing inputs");
  expect_refusal([&] { sparse_log_likelihood(x, y, RowMatrixX<double>::Zero(5, 3), h, vfe); },
                 "inducing inputs have 3 columns");
  RowMatrixX<double> u_nan = u;
  u_nan(2, 0) = std::nan("");
  expect_refusal([&] { sparse_log_likelihood(x, y, u_nan, h, vfe); },
                 "inducing inputs contain NaN");
  expect_refusal(
      [&] {
        sparse_posterior(x, y, u, {1.0, VectorXd::Ones(3), 0.1}, vfe);
      },
      "lengthscales has 3 entries");
}

}  // namespace
}  // namespace gpmpc

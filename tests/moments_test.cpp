// Tests of MomentEvaluator (docs/method.md §3, eq. (9)–(10)) against independent references:
// Monte Carlo sampling of w and of the GP posterior, finite differences, closed-form limits.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <new>
#include <random>
#include <string>
#include <unsupported/Eigen/AutoDiff>
#include <utility>
#include <vector>

#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/moments/psd_check.hpp"
#include "support/allocation_counter.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {

using test::random_covariance;
using test::random_feedback_covariance;
using test::random_gp_model;
using test::random_vector;
using test::RandomGpSettings;

constexpr double kEps = std::numeric_limits<double>::epsilon();

Moments evaluate_or_fail(MomentEvaluator& ev, MomentMethod m, const VectorXd& mu,
                         const MatrixXd& cov) {
  Moments out = ev.make_result();
  const MomentStatus s = ev.evaluate(m, mu, cov, out);
  EXPECT_EQ(s, MomentStatus::success) << to_string(s);
  return out;
}

double min_eigenvalue(const MatrixXd& m) {
  return Eigen::SelfAdjointEigenSolver<MatrixXd>(m, Eigen::EigenvaluesOnly).eigenvalues()[0];
}

// ---------------------------------------------------------------------------------------------
// Monte Carlo reference: w ~ N(μw, Σw), then z_i = μGP,i(w) + σGP,i(w) ξ_i with independent
// ξ_i ~ N(0, 1): given w the outputs are independent GPs; σ² is the latent variance, plus σv,i²
// with Noise::include. An output with prior mean m and scale s is z = m + s·g: its sample is
// m + s·(sample of g). Batched: the kernel matrices of a batch come from one GEMM.
struct Samples {
  MatrixXd w;  // n × D
  MatrixXd z;  // n × nz
};

Samples sample_moments(const GpModel& model, const VectorXd& mu, const MatrixXd& cov, Noise noise,
                       Index n, std::mt19937_64& rng) {
  const Index dim = model.input_dim(), nz = model.output_dim();
  const Eigen::SelfAdjointEigenSolver<MatrixXd> es(cov);
  const MatrixXd factor =
      es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();  // Σ = FFᵀ
  Samples s{MatrixXd(n, dim), MatrixXd(n, nz)};
  const Index batch = 2000;
  for (Index b0 = 0; b0 < n; b0 += batch) {
    const Index nb = std::min(batch, n - b0);
    MatrixXd w = factor * test::random_normal_matrix(rng, dim, nb);  // D × nb
    w.colwise() += mu;
    s.w.middleRows(b0, nb) = w.transpose();
    const MatrixXd xi = test::random_normal_matrix(rng, nz, nb);
    for (Index i = 0; i < nz; ++i) {
      const GpOutput& o = model.output(i);
      const auto& h = o.hyperparameters();
      VectorXd mean = VectorXd::Zero(nb);
      VectorXd var = VectorXd::Constant(nb, h.signal_variance());
      if (o.size() > 0) {
        const VectorXd inv_ell = h.lengthscales.cwiseInverse();
        const MatrixXd ws = inv_ell.asDiagonal() * w;                       // D × nb
        const MatrixXd xs = inv_ell.asDiagonal() * o.inputs().transpose();  // D × N
        MatrixXd k = -2.0 * xs.transpose() * ws;                            // N × nb
        k.colwise() += xs.colwise().squaredNorm().transpose();
        k.rowwise() += ws.colwise().squaredNorm();
        k = (h.signal_variance() * (-0.5 * k.array()).exp()).matrix();
        mean = k.transpose() * o.beta();
        o.cholesky_lower().triangularView<Eigen::Lower>().solveInPlace(k);
        var.array() -= k.colwise().squaredNorm().transpose().array();
        var = var.cwiseMax(0.0);
      }
      if (noise == Noise::include) var.array() += h.noise_variance();
      s.z.col(i).segment(b0, nb) =
          o.prior_mean() +
          o.output_scale() * (mean.array() + var.array().sqrt() * xi.row(i).transpose().array());
    }
  }
  return s;
}

// Compares moments with the sample estimates. Every check is 5 standard errors: for a mean,
// sd/√n with sd the sample standard deviation; for a covariance, the sample standard deviation
// of the products (x − x̄)(y − ȳ) over √n. By the CLT a 5σ check fails falsely with probability
// ~6e-7; the seeds are fixed anyway. Returns the number of failed checks (0 = consistent).
int count_monte_carlo_mismatches(const Samples& s, const Moments& m, bool report) {
  const double n = static_cast<double>(s.w.rows());
  const Index dim = s.w.cols(), nz = s.z.cols();
  const MatrixXd wc = s.w.rowwise() - s.w.colwise().mean();
  const MatrixXd zc = s.z.rowwise() - s.z.colwise().mean();
  int bad = 0;
  auto check = [&](const char* what, Index r, Index c, double estimate, double se, double value) {
    if (std::abs(estimate - value) <= 5 * se) return;
    ++bad;
    if (report)
      ADD_FAILURE() << what << "(" << r << "," << c << "): evaluator " << value << ", Monte Carlo "
                    << estimate << " ± " << se << " (5σ = " << 5 * se << ")";
  };
  for (Index i = 0; i < nz; ++i) {
    const double sd = std::sqrt(zc.col(i).squaredNorm() / (n - 1));
    check("mean", i, 0, s.z.col(i).mean(), sd / std::sqrt(n), m.mean[i]);
  }
  auto cov_check = [&](const char* what, Index r, Index c, const VectorXd& x, const VectorXd& y,
                       double value) {
    const VectorXd prod = x.cwiseProduct(y);
    const double est = prod.sum() / (n - 1);
    const double sd = std::sqrt((prod.array() - prod.mean()).square().sum() / (n - 1));
    check(what, r, c, est, sd / std::sqrt(n), value);
  };
  for (Index i = 0; i < nz; ++i)
    for (Index j = i; j < nz; ++j) cov_check("cov", i, j, zc.col(i), zc.col(j), m.cov(i, j));
  for (Index d = 0; d < dim; ++d)
    for (Index i = 0; i < nz; ++i)
      cov_check("cross_cov", d, i, wc.col(d), zc.col(i), m.cross_cov(d, i));
  return bad;
}

struct MonteCarloCase {
  const char* name;
  Index dim;
  std::vector<Index> sizes;
  Index nx;  // Σw rank-deficient feedback form with nu = dim − nx when nx < dim
  double cov_scale;
  Noise noise;
  std::uint64_t seed;
  bool taylor_must_fail;  // strongly nonlinear: the MC check must be able to reject Taylor
  std::vector<OutputScaling> scalings = {};  // prior mean and scale per output (default: none)
};

void PrintTo(const MonteCarloCase& c, std::ostream* os) { *os << c.name; }

class ExactMonteCarlo : public ::testing::TestWithParam<MonteCarloCase> {};

TEST_P(ExactMonteCarlo, AgreesWithSamplingOfInputAndPosterior) {
  const MonteCarloCase& c = GetParam();
  std::mt19937_64 rng(c.seed);
  const GpModel plain = random_gp_model(rng, c.dim, c.sizes);
  const GpModel model = c.scalings.empty() ? plain : test::with_scalings(plain, c.scalings);
  const double ell = std::sqrt(static_cast<double>(c.dim));  // typical lengthscale
  const VectorXd mu = random_vector(rng, c.dim, 1.0);
  const MatrixXd cov = c.nx < c.dim
                           ? random_feedback_covariance(rng, c.nx, c.dim - c.nx, c.cov_scale * ell)
                           : random_covariance(rng, c.dim, c.dim, c.cov_scale * ell);
  MomentEvaluator ev(model, c.noise);
  const Moments exact = evaluate_or_fail(ev, MomentMethod::exact, mu, cov);
  const Samples s = sample_moments(model, mu, cov, c.noise, 100000, rng);
  EXPECT_EQ(count_monte_carlo_mismatches(s, exact, true), 0) << c.name;
  if (c.taylor_must_fail) {
    // The check has power: the first-order approximation is rejected on the same samples.
    const Moments taylor = evaluate_or_fail(ev, MomentMethod::taylor, mu, cov);
    EXPECT_GT(count_monte_carlo_mismatches(s, taylor, false), 0) << c.name;
  }
}

INSTANTIATE_TEST_SUITE_P(
    Models, ExactMonteCarlo,
    ::testing::Values(
        MonteCarloCase{"D1_one_output", 1, {15}, 1, 0.6, Noise::exclude, 11, true},
        MonteCarloCase{"D3_two_outputs", 3, {25, 8}, 3, 0.4, Noise::exclude, 12, true},
        MonteCarloCase{
            "D3_feedback_with_prior_output", 3, {20, 0, 6}, 2, 0.4, Noise::include, 13, false},
        MonteCarloCase{
            "D10_three_outputs_feedback", 10, {40, 12, 25}, 6, 0.3, Noise::include, 14, false},
        MonteCarloCase{
            "D10_three_outputs_full_rank", 10, {30, 5, 18}, 10, 0.3, Noise::exclude, 15, false},
        MonteCarloCase{"D3_scaled_outputs_with_prior",
                       3,
                       {25, 8, 0},
                       2,
                       0.4,
                       Noise::include,
                       16,
                       false,
                       {{1.7, 2.5}, {-3.0, 0.4}, {0.5, 3.0}}},
        MonteCarloCase{
            "D1_scaled_one_output", 1, {15}, 1, 0.6, Noise::exclude, 17, true, {{-40.0, 12.0}}}),
    [](const ::testing::TestParamInfo<MonteCarloCase>& info) { return info.param.name; });

// ---------------------------------------------------------------------------------------------
// Σw → 0: every formula of (10) tends to the posterior at μw, at rate O(ε) for Σw = εΣ.
TEST(ExactMoments, SmallCovarianceConvergesToPosteriorAtRateEpsilon) {
  std::mt19937_64 rng(21);
  const GpModel model = random_gp_model(rng, 3, {20, 9, 14});
  const VectorXd mu = random_vector(rng, 3, 1.0);
  const MatrixXd cov = random_covariance(rng, 3, 3, 0.3);
  MomentEvaluator ev(model);
  const Moments post = evaluate_or_fail(ev, MomentMethod::mean_equivalent, mu, cov);
  auto gap = [&](double eps) {
    const Moments m = evaluate_or_fail(ev, MomentMethod::exact, mu, eps * cov);
    return std::max({(m.mean - post.mean).cwiseAbs().maxCoeff(),
                     (m.cov - post.cov).cwiseAbs().maxCoeff(),
                     (m.cross_cov - post.cross_cov).cwiseAbs().maxCoeff()});
  };
  const double g1 = gap(1e-3), g2 = gap(1e-4), g3 = gap(1e-5);
  // First order: the gap shrinks tenfold per decade of ε (next term O(ε²) → ratio 10(1 + O(ε))).
  EXPECT_NEAR(g1 / g2, 10.0, 0.5);
  EXPECT_NEAR(g2 / g3, 10.0, 0.5);
  EXPECT_LT(gap(1e-12), 1e-9);
}

TEST(ExactMoments, ZeroCovarianceGivesExactlyThePosterior) {
  std::mt19937_64 rng(22);
  const GpModel model = random_gp_model(rng, 4, {17, 0, 6});
  const VectorXd mu = random_vector(rng, 4, 1.0);
  const MatrixXd zero = MatrixXd::Zero(4, 4);
  for (Noise noise : {Noise::exclude, Noise::include}) {
    MomentEvaluator ev(model, noise);
    const Moments exact = evaluate_or_fail(ev, MomentMethod::exact, mu, zero);
    VectorXd mean(3), var(3);
    for (Index i = 0; i < 3; ++i) {
      mean[i] = model.output(i).mean(mu);
      var[i] = model.output(i).variance(mu, noise);
    }
    EXPECT_EQ(exact.mean, mean);
    EXPECT_EQ(exact.cov, MatrixXd(var.asDiagonal()));
    EXPECT_EQ(exact.cross_cov, MatrixXd::Zero(4, 3));
  }
}

// ---------------------------------------------------------------------------------------------
// Taylor, eq. (9): with Σw = I the cross covariance is Jᵀ itself; compare with central finite
// differences of the posterior mean (error O(h²) ≈ 1e-10 · |μ'''| plus rounding ε|μ|/h ≈ 1e-11).
TEST(TaylorMoments, JacobianMatchesFiniteDifferences) {
  std::mt19937_64 rng(31);
  const Index dim = 5;
  const GpModel model = random_gp_model(rng, dim, {30, 11, 0});
  const VectorXd mu = random_vector(rng, dim, 1.0);
  MatrixXd jt_fd(dim, 3);
  const double h = 1e-5;
  for (Index d = 0; d < dim; ++d) {
    VectorXd up = mu, down = mu, mu_up(3), mu_down(3);
    up[d] += h;
    down[d] -= h;
    model.mean(up, mu_up);
    model.mean(down, mu_down);
    jt_fd.row(d) = ((mu_up - mu_down) / (2 * h)).transpose();
  }
  MomentEvaluator ev(model);
  const Moments identity =
      evaluate_or_fail(ev, MomentMethod::taylor, mu, MatrixXd::Identity(dim, dim));
  EXPECT_EIGEN_NEAR(identity.cross_cov, jt_fd, 1e-8);

  const MatrixXd cov = random_feedback_covariance(rng, 3, 2, 0.4);
  const Moments m = evaluate_or_fail(ev, MomentMethod::taylor, mu, cov);
  const Moments me = evaluate_or_fail(ev, MomentMethod::mean_equivalent, mu, cov);
  EXPECT_EIGEN_NEAR(m.mean, me.mean, 0.0);
  EXPECT_EIGEN_NEAR(m.cross_cov, cov * jt_fd, 1e-8);
  const MatrixXd expected = me.cov + jt_fd.transpose() * cov * jt_fd;
  EXPECT_EIGEN_NEAR(m.cov, expected, 1e-8);
}

TEST(TaylorMoments, EqualsMeanEquivalentAtZeroCovariance) {
  std::mt19937_64 rng(32);
  const GpModel model = random_gp_model(rng, 3, {12, 7});
  const VectorXd mu = random_vector(rng, 3, 1.0);
  const MatrixXd zero = MatrixXd::Zero(3, 3);
  for (Noise noise : {Noise::exclude, Noise::include}) {
    MomentEvaluator ev(model, noise);
    const Moments t = evaluate_or_fail(ev, MomentMethod::taylor, mu, zero);
    const Moments me = evaluate_or_fail(ev, MomentMethod::mean_equivalent, mu, zero);
    EXPECT_EQ(t.mean, me.mean);
    EXPECT_EQ(t.cov, me.cov);
    EXPECT_EQ(t.cross_cov, me.cross_cov);
  }
}

// ---------------------------------------------------------------------------------------------
// Long lengthscales: scaling every lengthscale and dictionary point by s gives g_s(w) = g(w/s),
// so at a fixed Σw the GP looks ever more linear, and exact → Taylor. To leading order (second-
// order expansion of E[μ(w)], E[σ²(w)] and Stein's lemma for Cov(w, g(w))) the gaps in μz and
// Σz,ii fall like s⁻², the relative gap of Σwz like s⁻²: a 4× longer lengthscale divides them
// by 16 (1 + O(s⁻²)).
TEST(ExactMoments, LongLengthscalesApproachTaylor) {
  std::mt19937_64 rng(41);
  const Index dim = 4;
  const GpModel base = random_gp_model(rng, dim, {25, 10});
  const VectorXd mu0 = random_vector(rng, dim, 1.0);
  const MatrixXd cov = random_covariance(rng, dim, dim, 0.5);
  struct Gaps {
    double mean, var, cross;
  };
  auto gaps = [&](double s) {
    const GpModel model = test::scaled_gp_model(base, s);
    MomentEvaluator ev(model);
    const VectorXd mu = s * mu0;
    const Moments ex = evaluate_or_fail(ev, MomentMethod::exact, mu, cov);
    const Moments ta = evaluate_or_fail(ev, MomentMethod::taylor, mu, cov);
    return Gaps{(ex.mean - ta.mean).cwiseAbs().maxCoeff(),
                (ex.cov - ta.cov).diagonal().cwiseAbs().maxCoeff(),
                (ex.cross_cov - ta.cross_cov).norm() / ta.cross_cov.norm()};
  };
  const Gaps a = gaps(20), b = gaps(80);
  EXPECT_NEAR(a.mean / b.mean, 16.0, 1.0);
  EXPECT_NEAR(a.var / b.var, 16.0, 1.0);
  EXPECT_NEAR(a.cross / b.cross, 16.0, 1.0);
  EXPECT_LT(b.cross, 1e-3);  // and the approach is already close: Σwz within 0.1 %
}

// ---------------------------------------------------------------------------------------------
// Status and errors.
class MomentStatusTest : public ::testing::TestWithParam<MomentMethod> {
 protected:
  void expect_rejected(const VectorXd& mu, const MatrixXd& cov, MomentStatus expected) {
    std::mt19937_64 rng(51);
    const GpModel model = random_gp_model(rng, 3, {10, 4});
    MomentEvaluator ev(model, Noise::include);
    Moments out = ev.make_result();
    out.mean.setConstant(7);
    out.cov.setConstant(7);
    out.cross_cov.setConstant(7);
    EXPECT_EQ(ev.evaluate(GetParam(), mu, cov, out), expected);
    EXPECT_TRUE(out.mean.isZero(0));
    EXPECT_TRUE(out.cov.isZero(0));
    EXPECT_TRUE(out.cross_cov.isZero(0));
  }
};

TEST_P(MomentStatusTest, NonFiniteMeanOrCovariance) {
  const MatrixXd cov = 0.1 * MatrixXd::Identity(3, 3);
  VectorXd mu = VectorXd::Zero(3);
  mu[1] = std::numeric_limits<double>::quiet_NaN();
  expect_rejected(mu, cov, MomentStatus::input_not_finite);
  mu[1] = std::numeric_limits<double>::infinity();
  expect_rejected(mu, cov, MomentStatus::input_not_finite);
  MatrixXd bad = cov;
  bad(2, 0) = bad(0, 2) = std::numeric_limits<double>::quiet_NaN();
  expect_rejected(VectorXd::Zero(3), bad, MomentStatus::input_not_finite);
}

TEST_P(MomentStatusTest, AsymmetricCovariance) {
  MatrixXd cov = 0.1 * MatrixXd::Identity(3, 3);
  cov(0, 1) = 1e-3;
  expect_rejected(VectorXd::Zero(3), cov, MomentStatus::covariance_not_symmetric);
}

TEST_P(MomentStatusTest, IndefiniteCovariance) {
  MatrixXd cov = 0.1 * MatrixXd::Identity(3, 3);
  cov(0, 1) = cov(1, 0) = 0.2;  // eigenvalue 0.1 − 0.2 < 0
  expect_rejected(VectorXd::Zero(3), cov, MomentStatus::covariance_not_psd);
  expect_rejected(VectorXd::Zero(3), -cov.cwiseAbs(), MomentStatus::covariance_not_psd);
}

TEST_P(MomentStatusTest, OverflowingInput) {
  // Finite and PSD, but the moments overflow (e.g. Σw + Λ, or its square in the checks).
  expect_rejected(VectorXd::Zero(3), 1.7e308 * MatrixXd::Identity(3, 3),
                  MomentStatus::numerical_failure);
}

INSTANTIATE_TEST_SUITE_P(Methods, MomentStatusTest,
                         ::testing::Values(MomentMethod::mean_equivalent, MomentMethod::taylor,
                                           MomentMethod::exact));

TEST(MomentEvaluator, RoundingLevelAsymmetryAndNegativeEigenvaluesAreAccepted) {
  std::mt19937_64 rng(52);
  const GpModel model = random_gp_model(rng, 4, {12, 5});
  MomentEvaluator ev(model);
  // Rank 2: the zero eigenvalues come out of rounding as ±1e-17, well inside −1e-9·max(1,‖Σ‖).
  MatrixXd cov = random_feedback_covariance(rng, 2, 2, 0.5);
  cov(0, 1) *= 1 + 1e-12;
  Moments out = ev.make_result();
  EXPECT_EQ(ev.evaluate(MomentMethod::exact, VectorXd::Zero(4), cov, out), MomentStatus::success);
}

TEST(MomentEvaluator, WrongSizesThrowNamingTheSizes) {
  std::mt19937_64 rng(53);
  const GpModel model = random_gp_model(rng, 3, {5});
  MomentEvaluator ev(model);
  Moments out = ev.make_result();
  try {
    ev.evaluate(MomentMethod::exact, VectorXd::Zero(2), MatrixXd::Identity(3, 3), out);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("input dimension 3"), std::string::npos) << msg;
    EXPECT_NE(msg.find("size 2"), std::string::npos) << msg;
  }
  EXPECT_THROW(ev.evaluate(MomentMethod::taylor, VectorXd::Zero(3), MatrixXd::Identity(3, 2), out),
               std::invalid_argument);
  EXPECT_THROW(
      ev.evaluate(MomentMethod::mean_equivalent, VectorXd::Zero(3), MatrixXd::Identity(4, 4), out),
      std::invalid_argument);
  EXPECT_THROW(MomentEvaluator{GpModel{}}, std::invalid_argument);
}

TEST(MomentEvaluator, ResizesAForeignResult) {
  std::mt19937_64 rng(54);
  const GpModel model = random_gp_model(rng, 3, {8, 3});
  MomentEvaluator ev(model);
  Moments out;  // empty
  ASSERT_EQ(
      ev.evaluate(MomentMethod::exact, VectorXd::Zero(3), 0.1 * MatrixXd::Identity(3, 3), out),
      MomentStatus::success);
  EXPECT_EQ(out.mean.size(), 2);
  EXPECT_EQ(out.cov.rows(), 2);
  EXPECT_EQ(out.cross_cov.rows(), 3);
  EXPECT_EQ(out.cross_cov.cols(), 2);
  EXPECT_EQ(ev.input_dim(), 3);
  EXPECT_EQ(ev.output_dim(), 2);
  EXPECT_EQ(&ev.model(), &model);
  EXPECT_EQ(ev.noise(), Noise::exclude);
}

// ---------------------------------------------------------------------------------------------
// Σz is symmetric PSD for any valid Σw (full rank, rank-deficient, feedback form, zero), for
// every method. Two copies of one low-noise output make Σz nearly singular: its small
// eigenvalue is E[σ²(w)] = Σz,00 − Σz,01, below the rounding of (10b)–(10c) where
// ε·cond(K)·σg²·‖ΣwΛ⁻¹‖ exceeds it (docs/method.md §3), and the projection keeps Σz PSD there.
struct PsdCase {
  GpModel model;
};

std::vector<PsdCase> psd_cases(std::mt19937_64& rng) {
  std::vector<PsdCase> cases;
  cases.push_back({random_gp_model(rng, 4, {15, 10, 5})});
  RandomGpSettings low_noise;
  low_noise.noise_std_min = low_noise.noise_std_max = 1e-3;
  const GpOutput dup4 = test::random_gp_output(rng, 4, 40, low_noise);
  cases.push_back({GpModel({dup4, dup4, test::random_gp_output(rng, 4, 7)})});
  low_noise.noise_std_min = low_noise.noise_std_max = 1e-4;
  const GpOutput dup1 = test::random_gp_output(rng, 1, 40, low_noise);
  cases.push_back({GpModel({dup1, dup1})});
  return cases;
}

TEST(MomentEvaluator, OutputCovarianceIsSymmetricPsdForRandomInputs) {
  std::mt19937_64 rng(61);
  std::uniform_real_distribution<double> log_scale(-4.0, 1.0);
  for (const PsdCase& c : psd_cases(rng)) {
    const Index dim = c.model.input_dim();
    std::uniform_int_distribution<Index> rank_dist(0, dim);
    MomentEvaluator ev(c.model);
    Moments out = ev.make_result();
    for (int trial = 0; trial < 150; ++trial) {
      const double scale = std::pow(10.0, log_scale(rng));
      const MatrixXd cov = trial % 3 == 0 && dim > 1
                               ? random_feedback_covariance(rng, dim / 2, dim - dim / 2, scale)
                               : random_covariance(rng, dim, rank_dist(rng), scale);
      const VectorXd mu = random_vector(rng, dim, 1.5);
      for (MomentMethod m :
           {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
        ASSERT_EQ(ev.evaluate(m, mu, cov, out), MomentStatus::success);
        ASSERT_TRUE(out.cov.allFinite());
        EXPECT_EQ(out.cov, out.cov.transpose());
        EXPECT_GE(out.cov.diagonal().minCoeff(), 0.0);
        // After a projection, V·max(Λ, 0)·Vᵀ is PSD up to the rounding of that one product.
        const double norm = out.cov.cwiseAbs().rowwise().sum().maxCoeff();
        const double lmin = min_eigenvalue(out.cov);
        EXPECT_GE(lmin, -8.0 * 3 * kEps * norm)
            << "trial " << trial << " method " << static_cast<int>(m);
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// Numerical edge cases. Models: duplicated training inputs, noise 1e-8, very long
// and very short lengthscales, a one-point dictionary; input covariances with eigenvalues
// spread from 1e-14 to 1e2, exactly singular, and zero. Every method must either succeed with
// finite, exactly symmetric, PSD moments (eigenvalues ≥ −8·nz·ε·‖Σz‖∞, the rounding of the
// projection) and a finite cross-covariance, or return a non-success status with the result
// zeroed. A model whose Gram matrix cannot be factorised is refused at construction, with a
// message naming the problem (std::invalid_argument), which is also acceptable.
struct EdgeModel {
  const char* name;
  std::function<GpModel(std::mt19937_64&)> make;
};

GpOutput edge_output(std::mt19937_64& rng, Index dim, Index n, double lengthscale, double noise_std,
                     bool duplicate) {
  RowMatrixX<double> inputs(duplicate ? 2 * n : n, dim);
  for (Index t = 0; t < n; ++t) {
    inputs.row(t) = random_vector(rng, dim, 1.5).transpose();
    if (duplicate) inputs.row(n + t) = inputs.row(t);
  }
  VectorXd targets =
      (inputs.col(0).array() * 2).sin().matrix() + 0.1 * random_vector(rng, inputs.rows(), 1.0);
  SeArdHyperparameters h;
  h.signal_std = 1.2;
  h.lengthscales = VectorXd::Constant(dim, lengthscale);
  h.noise_std = noise_std;
  return GpOutput(h, std::move(inputs), std::move(targets));
}

std::vector<EdgeModel> edge_models() {
  auto three = [](double ell, double noise, bool dup, Index n) {
    return [=](std::mt19937_64& rng) {
      return GpModel({edge_output(rng, 3, n, ell, noise, dup),
                      edge_output(rng, 3, n / 2 + 1, ell, noise, dup),
                      edge_output(rng, 3, 1, ell, noise, false)});
    };
  };
  return {{"duplicated inputs", three(1.0, 0.1, true, 12)},
          {"noise 1e-8", three(0.3, 1e-8, false, 12)},
          {"lengthscales 1e6", three(1e6, 0.1, false, 12)},
          {"lengthscales 1e-6", three(1e-6, 0.1, false, 12)},
          {"one-point dictionary", three(1.0, 0.1, false, 1)},
          {"small D, duplicated, noise 1e-4", [](std::mt19937_64& rng) {
             return GpModel({edge_output(rng, 1, 20, 0.5, 1e-4, true),
                             edge_output(rng, 1, 3, 0.5, 1e-4, false)});
           }}};
}

std::vector<MatrixXd> edge_covariances(std::mt19937_64& rng, Index dim) {
  const MatrixXd rot =
      Eigen::HouseholderQR<MatrixXd>(test::random_normal_matrix(rng, dim, dim)).householderQ();
  std::vector<MatrixXd> covs;
  VectorXd spread(dim);  // log-spaced from 1e-14 to 1e2
  for (Index d = 0; d < dim; ++d)
    spread[d] = std::pow(10.0, -14.0 + 16.0 * d / std::max<Index>(1, dim - 1));
  covs.push_back(rot * spread.asDiagonal() * rot.transpose());
  covs.push_back(1e-14 * MatrixXd::Identity(dim, dim));
  covs.push_back(1e2 * MatrixXd::Identity(dim, dim));
  const VectorXd v = random_vector(rng, dim, 1.0);
  covs.push_back(v * v.transpose());  // exactly rank one
  covs.push_back(MatrixXd::Zero(dim, dim));
  for (MatrixXd& c : covs) c = (0.5 * (c + c.transpose())).eval();
  return covs;
}

TEST(MomentEvaluator, EdgeCaseModelsAndCovariancesGiveFinitePsdMomentsOrAStatus) {
  std::mt19937_64 rng(2026);
  int successes = 0, refused_models = 0, statuses = 0;
  for (const EdgeModel& em : edge_models()) {
    GpModel model;
    try {
      model = em.make(rng);
    } catch (const std::invalid_argument& e) {
      ++refused_models;
      EXPECT_NE(std::string(e.what()).find("Gram"), std::string::npos)
          << em.name << ": " << e.what();
      continue;
    }
    const Index dim = model.input_dim(), nz = model.output_dim();
    MomentEvaluator ev(model);
    Moments out = ev.make_result();
    for (const MatrixXd& cov : edge_covariances(rng, dim)) {
      for (const double mean_scale : {0.0, 1.0, 1e3}) {
        const VectorXd mu = random_vector(rng, dim, 1.0) * mean_scale;
        for (MomentMethod m :
             {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
          const MomentStatus st = ev.evaluate(m, mu, cov, out);
          const std::string where =
              std::string(em.name) + ", method " + std::to_string(static_cast<int>(m));
          if (!holds_moments(st)) {
            ++statuses;
            EXPECT_TRUE(out.mean.isZero(0) && out.cov.isZero(0) && out.cross_cov.isZero(0))
                << where;
            continue;
          }
          ++successes;
          ASSERT_TRUE(out.mean.allFinite() && out.cov.allFinite() && out.cross_cov.allFinite() &&
                      out.cross_gain.allFinite())
              << where;
          EXPECT_EQ(out.cov, out.cov.transpose()) << where;
          const double norm = out.cov.cwiseAbs().rowwise().sum().maxCoeff();
          EXPECT_GE(min_eigenvalue(out.cov), -8.0 * static_cast<double>(nz) * kEps * norm) << where;
          // No blow-up from ill conditioning: the posterior mean is bounded by B = σ²Σ|β|
          // everywhere, so |E[g]| ≤ B and Var[g] ≤ σ² + B² (exact, mean equivalence); its
          // gradient by B e^{−½}/ℓmin, so Taylor's variance ≤ σ² + (B e^{−½}/ℓmin)² λmax(Σw).
          const double cov_norm = cov.operatorNorm();
          for (Index i = 0; i < nz; ++i) {
            const auto& o = model.output(i);
            const double s2 = o.hyperparameters().signal_variance();
            const double b = s2 * o.beta().lpNorm<1>() * (1 + 1e-9);
            const double slope = b * std::exp(-0.5) / o.hyperparameters().lengthscales.minCoeff();
            const double var_max =
                m == MomentMethod::taylor ? s2 + slope * slope * cov_norm : s2 + b * b;
            EXPECT_LE(std::abs(out.mean[i]), b) << where;
            EXPECT_LE(out.cov(i, i), var_max * (1 + 1e-9)) << where;
          }
        }
      }
    }
  }
  EXPECT_GT(successes, 200);  // the cases are mostly well defined: most must succeed
  RecordProperty("successes", successes);
  RecordProperty("statuses", statuses);
  RecordProperty("refused_models", refused_models);
}

// PsdProjector against Eigen's eigen-decomposition: V·max(Λ, 0)·Vᵀ for indefinite input, the
// input unchanged (bitwise) if it is PSD.
TEST(PsdProjector, MatchesEigenDecompositionReference) {
  std::mt19937_64 rng(66);
  for (Index n = 1; n <= 6; ++n) {
    PsdProjector proj(n);
    for (int trial = 0; trial < 50; ++trial) {
      MatrixXd a = test::random_normal_matrix(rng, n, n);
      a = (0.5 * (a + a.transpose())).eval();
      if (trial % 5 == 0) a = random_covariance(rng, n, n - 1, 1.0);  // singular PSD
      const Eigen::SelfAdjointEigenSolver<MatrixXd> es(a);
      const MatrixXd expected = es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() *
                                es.eigenvectors().transpose();
      const bool indefinite = es.eigenvalues()[0] < -1e-12;
      MatrixXd b = a;
      const bool changed = proj.project(b);
      if (indefinite) {
        EXPECT_TRUE(changed);
      }
      if (!changed) {
        EXPECT_EQ(b, a);
      }
      EXPECT_EIGEN_NEAR(b, expected, 1e-13 * (1 + a.norm()));
      EXPECT_EQ(b, b.transpose());
      VectorXd ev = proj.eigenvalues();
      std::sort(ev.data(), ev.data() + n);
      EXPECT_EIGEN_NEAR(ev, es.eigenvalues(), 1e-13 * (1 + a.norm()));
    }
  }
}

// PsdCheck against the eigenvalues it stands for: A = B + t·vvᵀ with B semidefinite (v spans
// its null space, δ = 1e-9·max(1, ‖B‖∞)) is accepted for t ∈ {0, −δ/10} and refused for
// t = −10δ: away from the tolerance by more than rounding, at every scale, on both of the
// Cholesky factor's paths (n ≤ 4 and above).
TEST(PsdCheck, AgreesWithTheSmallestEigenvalueAwayFromItsTolerance) {
  std::mt19937_64 rng(67);
  for (Index n = 1; n <= 12; ++n) {
    PsdCheck check(n);
    for (const double scale : {1e-6, 1.0, 1e6}) {
      const MatrixXd v = test::random_normal_matrix(rng, n, n).householderQr().householderQ();
      VectorXd eigenvalues =
          scale * (test::random_normal_matrix(rng, n, 1).cwiseAbs().array() + 0.1);
      eigenvalues[0] = 0;
      const MatrixXd b = v * eigenvalues.asDiagonal() * v.transpose();
      const double delta = PsdCheck::relative_tolerance * std::max(1.0, PsdCheck::infinity_norm(b));
      EXPECT_DOUBLE_EQ(PsdCheck::infinity_norm(b), b.cwiseAbs().rowwise().sum().maxCoeff());
      for (const double t : {0.0, -0.1 * delta, -10 * delta}) {
        MatrixXd a = b + t * v.col(0) * v.col(0).transpose();
        a = (0.5 * (a + a.transpose())).eval();
        EXPECT_EQ(check.accepts(a), t > -delta)
            << "n = " << n << ", scale " << scale << ", t = " << t;
      }
    }
  }
}

// The noise option adds exactly σv,i² to Σz,ii, the same way for every method, and changes
// nothing else.
TEST(MomentEvaluator, NoiseIncludeAddsNoiseVarianceToTheDiagonal) {
  std::mt19937_64 rng(62);
  const GpModel model = random_gp_model(rng, 3, {20, 0, 9});
  MomentEvaluator without(model, Noise::exclude), with(model, Noise::include);
  const VectorXd mu = random_vector(rng, 3, 1.0);
  for (const MatrixXd& cov :
       {random_covariance(rng, 3, 3, 0.4), random_feedback_covariance(rng, 2, 1, 0.4),
        MatrixXd(MatrixXd::Zero(3, 3))})
    for (MomentMethod m :
         {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
      const Moments a = evaluate_or_fail(without, m, mu, cov);
      const Moments b = evaluate_or_fail(with, m, mu, cov);
      EXPECT_EQ(a.mean, b.mean);
      EXPECT_EQ(a.cross_cov, b.cross_cov);
      for (Index i = 0; i < 3; ++i)
        for (Index j = 0; j < 3; ++j) {
          if (i != j) {
            EXPECT_EQ(a.cov(i, j), b.cov(i, j));
            continue;
          }
          const double sv2 = model.output(i).hyperparameters().noise_variance();
          EXPECT_NEAR(b.cov(i, i) - a.cov(i, i), sv2, 2 * kEps * b.cov(i, i));  // one rounding
        }
    }
}

// An output with an empty dictionary is the prior: μ = 0, σ² = σg², uncorrelated with w.
TEST(MomentEvaluator, EmptyDictionaryIsThePrior) {
  std::mt19937_64 rng(63);
  const GpModel model = random_gp_model(rng, 3, {0, 10, 0});
  MomentEvaluator ev(model);
  const VectorXd mu = random_vector(rng, 3, 1.0);
  const MatrixXd cov = random_covariance(rng, 3, 3, 0.5);
  for (MomentMethod m :
       {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
    const Moments r = evaluate_or_fail(ev, m, mu, cov);
    for (Index i : {0, 2}) {
      EXPECT_EQ(r.mean[i], 0.0);
      EXPECT_NEAR(r.cov(i, i), model.output(i).hyperparameters().signal_variance(), 1e-15);
      EXPECT_TRUE(r.cross_cov.col(i).isZero(0));
      for (Index j = 0; j < 3; ++j) {
        if (j != i) {
          EXPECT_NEAR(r.cov(i, j), 0.0, 1e-15);
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------------------
// A prior mean m and output scale s (z = m + s·g, OutputScaling): for every method, noise
// option and Σw (full, singular, zero) the moments of z are those of the plain g mapped,
// μz = m + s·μg, Σz,ij = si sj Σg,ij (+ si²σv,i² on the diagonal with Noise::include),
// Σwz[:, i] = si Σwg[:, i], Gi likewise. The evaluator maps its own g moments, so the two
// differ by the rounding of the map (and of the PSD clipping of Σz, at rounding level).
const std::vector<OutputScaling> kScalings = {{1.7, 2.5}, {-3.0, 0.4}, {0.5, 1.0}};

TEST(MomentEvaluator, PriorMeanAndScaleMapThePlainMoments) {
  std::mt19937_64 rng(66);
  const GpModel plain = random_gp_model(rng, 3, {20, 0, 9});
  const GpModel scaled = test::with_scalings(plain, kScalings);
  const VectorXd mu = random_vector(rng, 3, 1.0);
  for (Noise noise : {Noise::exclude, Noise::include}) {
    MomentEvaluator ev_plain(plain, Noise::exclude), ev_scaled(scaled, noise);
    for (const MatrixXd& cov :
         {random_covariance(rng, 3, 3, 0.4), random_feedback_covariance(rng, 2, 1, 0.4),
          MatrixXd(MatrixXd::Zero(3, 3))})
      for (MomentMethod m :
           {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
        const Moments g = evaluate_or_fail(ev_plain, m, mu, cov);
        const Moments z = evaluate_or_fail(ev_scaled, m, mu, cov);
        const std::string what = "method " + std::to_string(static_cast<int>(m)) + " noise " +
                                 std::to_string(static_cast<int>(noise));
        for (Index i = 0; i < 3; ++i) {
          const double mi = kScalings[std::size_t(i)].prior_mean;
          const double si = kScalings[std::size_t(i)].output_scale;
          const double want_mean = mi + si * g.mean[i];
          EXPECT_NEAR(z.mean[i], want_mean, 4 * kEps * (std::abs(mi) + std::abs(want_mean)))
              << what;
          EXPECT_EIGEN_NEAR(z.cross_cov.col(i), VectorXd(si * g.cross_cov.col(i)),
                            4 * kEps * si * g.cross_cov.norm());
          EXPECT_EIGEN_NEAR(z.cross_gain.col(i), VectorXd(si * g.cross_gain.col(i)),
                            4 * kEps * si * g.cross_gain.norm());
          for (Index j = 0; j < 3; ++j) {
            const double sj = kScalings[std::size_t(j)].output_scale;
            double want = si * sj * g.cov(i, j);
            if (i == j && noise == Noise::include)
              want += si * si * plain.output(i).hyperparameters().noise_variance();
            EXPECT_NEAR(z.cov(i, j), want, 1e-14 * si * sj * (1 + g.cov.norm()))
                << what << " cov " << i << j;
          }
        }
      }
  }
}

// An independent check of the scale: s·g is the GP with σg' = s·σg, σv' = s·σv on the
// targets s·Z (K' = s²K, β' = β/s: a different computation, equal moments). The prior mean
// is kept in both. Agreement to the rounding of the two factorisations.
TEST(MomentEvaluator, OutputScaleEqualsTheScaledHyperparameters) {
  std::mt19937_64 rng(67);
  const Index dim = 3;
  const GpModel plain = random_gp_model(rng, dim, {20, 0, 9});
  const GpModel scaled = test::with_scalings(plain, kScalings);
  std::vector<GpOutput> folded_outputs;
  for (Index i = 0; i < plain.output_dim(); ++i) {
    const GpOutput& o = plain.output(i);
    const OutputScaling& sc = kScalings[std::size_t(i)];
    SeArdHyperparameters h = o.hyperparameters();
    h.signal_std *= sc.output_scale;
    h.noise_std *= sc.output_scale;
    folded_outputs.emplace_back(h, o.inputs(), VectorXd(sc.output_scale * o.targets()),
                                OutputScaling{sc.prior_mean, 1.0});
  }
  const GpModel folded(std::move(folded_outputs));
  const VectorXd mu = random_vector(rng, dim, 1.0);
  for (Noise noise : {Noise::exclude, Noise::include}) {
    MomentEvaluator ev_scaled(scaled, noise), ev_folded(folded, noise);
    for (const MatrixXd& cov :
         {random_covariance(rng, dim, dim, 0.4), random_feedback_covariance(rng, 2, 1, 0.4),
          MatrixXd(MatrixXd::Zero(dim, dim))})
      for (MomentMethod m :
           {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
        const Moments a = evaluate_or_fail(ev_scaled, m, mu, cov);
        const Moments b = evaluate_or_fail(ev_folded, m, mu, cov);
        SCOPED_TRACE("method " + std::to_string(static_cast<int>(m)));
        EXPECT_EIGEN_NEAR(a.mean, b.mean, 1e-12 * (1 + b.mean.norm()));
        EXPECT_EIGEN_NEAR(a.cov, b.cov, 1e-12 * (1 + b.cov.norm()));
        EXPECT_EIGEN_NEAR(a.cross_cov, b.cross_cov, 1e-12 * (1 + b.cross_cov.norm()));
        EXPECT_EIGEN_NEAR(a.cross_gain, b.cross_gain, 1e-12 * (1 + b.cross_gain.norm()));
      }
  }
}

// Relabelling the outputs relabels the moments (the pair loop treats i < j and i = j alike).
TEST(ExactMoments, OutputOrderIsImmaterial) {
  std::mt19937_64 rng(64);
  const GpModel model = random_gp_model(rng, 3, {14, 5, 9});
  const GpModel swapped(std::vector<GpOutput>{model.output(2), model.output(0), model.output(1)});
  const VectorXd mu = random_vector(rng, 3, 1.0);
  const MatrixXd cov = random_covariance(rng, 3, 3, 0.5);
  MomentEvaluator ea(model), eb(swapped);
  const Moments a = evaluate_or_fail(ea, MomentMethod::exact, mu, cov);
  const Moments b = evaluate_or_fail(eb, MomentMethod::exact, mu, cov);
  const Eigen::Vector3i perm(2, 0, 1);  // output k of `swapped` is output perm[k] of `model`
  for (Index k = 0; k < 3; ++k) {
    EXPECT_NEAR(b.mean[k], a.mean[perm[k]], 1e-14);
    EXPECT_EIGEN_NEAR(b.cross_cov.col(k), a.cross_cov.col(perm[k]), 1e-14);
    for (Index l = 0; l < 3; ++l) EXPECT_NEAR(b.cov(k, l), a.cov(perm[k], perm[l]), 1e-14);
  }
}

// ---------------------------------------------------------------------------------------------
// The cross gain G with Σwz = Σw G (moments.hpp), which lets a caller map Cov(w, z) back to a
// variable v with w = S·v without inverting a singular Σw: consistent with cross_cov for every
// method; Jᵀ for Taylor, 0 for mean equivalence; the exact G tends to Jᵀ as Σw → 0 (first
// order, like every formula of (10)) and is Jᵀ at Σw = 0.
TEST(MomentEvaluator, CrossGainReproducesCrossCovariance) {
  std::mt19937_64 rng(65);
  const Index dim = 4;
  const GpModel model = random_gp_model(rng, dim, {18, 0, 7});
  MomentEvaluator ev(model);
  const VectorXd mu = random_vector(rng, dim, 1.0);
  for (const MatrixXd& cov :
       {random_covariance(rng, dim, dim, 0.5), random_feedback_covariance(rng, 2, 2, 0.5),
        random_covariance(rng, dim, 1, 0.5)})
    for (MomentMethod m :
         {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
      const Moments r = evaluate_or_fail(ev, m, mu, cov);
      EXPECT_EIGEN_NEAR(r.cross_cov, cov * r.cross_gain,
                        1e-14 * (1 + cov.norm() * r.cross_gain.norm()));
      if (m == MomentMethod::mean_equivalent) {
        EXPECT_TRUE(r.cross_gain.isZero(0));
      }
    }
  const Moments taylor =
      evaluate_or_fail(ev, MomentMethod::taylor, mu, MatrixXd::Identity(dim, dim));
  const MatrixXd jt = taylor.cross_cov;  // = Jᵀ (Σw = I), itself checked against FD above
  EXPECT_EIGEN_NEAR(taylor.cross_gain, jt, 1e-15);
  const Moments at_zero = evaluate_or_fail(ev, MomentMethod::exact, mu, MatrixXd::Zero(dim, dim));
  EXPECT_EIGEN_NEAR(at_zero.cross_gain, jt, 1e-15);
  const MatrixXd cov = random_covariance(rng, dim, dim, 0.5);
  auto gap = [&](double eps) {
    return (evaluate_or_fail(ev, MomentMethod::exact, mu, eps * cov).cross_gain - jt)
        .cwiseAbs()
        .maxCoeff();
  };
  EXPECT_NEAR(gap(1e-3) / gap(1e-4), 10.0, 0.5);
}

// ---------------------------------------------------------------------------------------------
// evaluate() does not allocate for double, for every method, including the Σw = 0 path and a
// dictionary larger than one panel.
TEST(MomentEvaluator, EvaluateDoesNotAllocate) {
  std::mt19937_64 rng(71);
  const GpModel plain = random_gp_model(rng, 10, {200, 30, 100});
  // With a prior mean and output scale too (their mapping of the moments).
  const GpModel scaled = test::with_scalings(plain, kScalings);
  const VectorXd mu = random_vector(rng, 10, 1.0);
  const MatrixXd full = random_covariance(rng, 10, 10, 0.3);
  const MatrixXd feedback = random_feedback_covariance(rng, 6, 4, 0.3);
  const MatrixXd zero = MatrixXd::Zero(10, 10);
  MatrixXd bad = full;
  bad(0, 1) += 1.0;
  for (const GpModel* model : {&plain, &scaled}) {
    MomentEvaluator ev(*model, Noise::include);
    Moments out = ev.make_result();
    for (const MatrixXd* cov :
         std::initializer_list<const MatrixXd*>{&full, &feedback, &zero, &bad})
      for (MomentMethod m :
           {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
        ev.evaluate(m, mu, *cov, out);  // warm-up (lazily initialised statics such as cache sizes)
        MomentStatus s = MomentStatus::success;
        const long n = test::allocations_during([&] { s = ev.evaluate(m, mu, *cov, out); });
        EXPECT_EQ(n, 0) << "method " << static_cast<int>(m)
                        << (model == &scaled ? " (scaled)" : "");
        EXPECT_EQ(s, cov == &bad ? MomentStatus::covariance_not_symmetric : MomentStatus::success);
      }
  }
  // The PSD projection (Jacobi) does not allocate either: the low-noise twins need it.
  std::mt19937_64 rng2(61);
  const std::vector<PsdCase> cases = psd_cases(rng2);
  MomentEvaluator twins(cases[2].model);
  Moments t_out = twins.make_result();
  PsdProjector proj(2);
  bool projected = false;
  for (int trial = 0; trial < 200 && !projected; ++trial) {
    const VectorXd m1 = random_vector(rng2, 1, 1.5);
    const MatrixXd c1 = random_covariance(rng2, 1, 1, 0.1);
    ASSERT_EQ(twins.evaluate(MomentMethod::exact, m1, c1, t_out), MomentStatus::success);
    MatrixXd copy = t_out.cov;
    const bool singular = std::abs(min_eigenvalue(t_out.cov)) <= 8.0 * 2 * kEps * t_out.cov.norm();
    if (!singular) continue;
    projected = true;
    const long n = test::allocations_during([&] {
      twins.evaluate(MomentMethod::exact, m1, c1, t_out);
      proj.project(copy);
    });
    EXPECT_EQ(n, 0) << "PSD projection";
  }
  EXPECT_TRUE(projected);

  // The counter itself works (a test that cannot fail proves nothing).
  const long n = test::allocations_during([] {
    MatrixXd eigen_heap(50, 50);
    eigen_heap.setZero();
    std::vector<int> std_heap(50);
    (void)std_heap;
  });
  EXPECT_GE(n, test::allocation_counter_sees_malloc() ? 2 : 1);
}

// ---------------------------------------------------------------------------------------------
// Two implementations of (10f,g) must agree: for D ≤ 4 the double evaluator lays the Qij
// exponents out flat (on the baseline path in runs of at most 4096 entries: the 100-point
// output's triangle, 5050 entries, takes two; on the SIMD paths column by column in
// registers, the dictionary sizes leaving every tail of 4 and 8 lanes), while an AD evaluator
// always takes the GEMM-panel path. Same formulas, different summation order and exp:
// rounding only. Each Q entry ≤ σi²σj² carries
// a relative error of ≲ ε·|exponent| (≲ 30ε here) + the exp's few ε, so the sums (10b,c)
// differ by at most ~100ε · σi²σj² · Σ|weights| (weights Ki⁻¹ − βiβiᵀ or βiβjᵀ), the mean
// (10a) by ~100ε · σi² · Σ|βi|.
TEST(ExactMoments, SmallDimensionPathMatchesThePanelPath) {
  using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;
  for (const Index dim : {1, 2, 3, 4}) {
    std::mt19937_64 rng(90 + static_cast<unsigned>(dim));
    const GpModel model = random_gp_model(rng, dim, {100, 30, 13, 1});
    const Index nz = model.output_dim();
    const GpModelTpl<AD> model_ad = model.cast<AD>();
    const VectorXd mu = random_vector(rng, dim, 1.0);
    const MatrixXd cov = random_covariance(rng, dim, dim, 0.4);
    MomentEvaluatorTpl<AD> ev_ad(model_ad);
    MomentsTpl<AD> r = ev_ad.make_result();
    ASSERT_EQ(ev_ad.evaluate(MomentMethod::exact, mu.cast<AD>(), cov.cast<AD>(), r),
              MomentStatus::success);
    auto sigma2 = [&](Index i) { return model.output(i).hyperparameters().signal_variance(); };
    auto beta_l1 = [&](Index i) { return model.output(i).beta().lpNorm<1>(); };
    for (const SimdPath path : {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512}) {
      if (!simd_path_supported(path)) continue;
      MomentEvaluator ev(model);
      ev.set_simd_path(path);
      const Moments value = evaluate_or_fail(ev, MomentMethod::exact, mu, cov);
      const std::string where = std::string(to_string(path)) + ", D " + std::to_string(dim);
      for (Index i = 0; i < nz; ++i) {
        const double tol_mean = 100 * kEps * sigma2(i) * beta_l1(i);
        EXPECT_NEAR(r.mean[i].value(), value.mean[i], tol_mean) << where;
        for (Index d = 0; d < dim; ++d)
          EXPECT_NEAR(r.cross_cov(d, i).value(), value.cross_cov(d, i), tol_mean * cov.norm())
              << where;
        for (Index j = 0; j < nz; ++j) {
          const auto& o = model.output(i);
          const double weights =
              i == j ? (o.gram_inverse() - o.beta() * o.beta().transpose()).lpNorm<1>()
                     : beta_l1(i) * beta_l1(j);
          EXPECT_NEAR(r.cov(i, j).value(), value.cov(i, j),
                      100 * kEps * sigma2(i) * sigma2(j) * weights)
              << where << " cov " << i << j;
        }
      }
    }
  }
}

// The SIMD exponentials of (10f) against std::exp: relative error ≤ 4ε over the clamped range
// (the kernels claim 2.2ε), every tail length, and the clamp itself: the kernel of every
// SimdPath the CPU runs (SSE2 for the baseline on x86-64).
TEST(VectorExp, KernelsMatchStdExpOverTheClampedRange) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> arg(detail::kExpLowest, detail::kExpHighest);
  std::uniform_real_distribution<double> small(-5.0, 5.0);
  for (const SimdPath path : {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512}) {
    if (!simd_path_supported(path)) continue;
    const char* name = to_string(path);
    auto kernel = [path](double* e, const double* row, double c, Index n) {
      detail::exp_of_sum_inplace(e, row, c, n, path);
    };
    for (Index n = 0; n <= 67; ++n) {
      std::vector<double> e(static_cast<std::size_t>(n)), row(e.size()), x(e.size());
      for (std::size_t i = 0; i < e.size(); ++i) {
        const bool wide = i % 3 == 0;  // a third over the whole range, the rest near 0
        row[i] = small(rng);
        const double total = wide ? arg(rng) : small(rng);
        e[i] = total - row[i] - 0.25;  // so that e + row + c = total (up to rounding)
        x[i] = e[i] + row[i] + 0.25;
      }
      kernel(e.data(), row.data(), 0.25, n);
      for (std::size_t i = 0; i < e.size(); ++i)
        ASSERT_NEAR(e[i], std::exp(x[i]), 4 * kEps * std::exp(x[i])) << name << " n " << n;
    }
    double clamped[4] = {-1e4, 1e4, -709.5, 0.0};
    const double zero[4] = {0, 0, 0, 0};
    kernel(clamped, zero, 0.0, 4);
    EXPECT_NEAR(clamped[0], std::exp(detail::kExpLowest), 4 * kEps * std::exp(detail::kExpLowest))
        << name;
    EXPECT_TRUE(std::isfinite(clamped[1])) << name;
    EXPECT_GT(clamped[2], 0.0) << name;
    EXPECT_EQ(clamped[3], 1.0) << name;
    double shifted[5] = {0, 1, 2, 3, 4};
    detail::exp_shifted_inplace(shifted, -1.0, 5, path);
    for (int i = 0; i < 5; ++i)
      EXPECT_NEAR(shifted[i], std::exp(i - 1.0), 4 * kEps * std::exp(i - 1.0)) << name;
  }
}

// The SIMD e^x − 1 of Cij = Qij − qiqjᵀ against std::expm1: relative error ≤ 4ε over the
// clamped range and, what the kernel is for, also for |x| down to 1e-300, where e^x − 1
// computed from e^x would keep no digit; every tail length, the clamp, and 0 ↦ 0 exactly.
TEST(VectorExp, Expm1KernelsMatchStdExpm1AlsoNearZero) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> arg(detail::kExpLowest, detail::kExpm1Highest);
  std::uniform_real_distribution<double> log_tiny(-300.0, 0.0);
  for (const SimdPath path : {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512}) {
    if (!simd_path_supported(path)) continue;
    const char* name = to_string(path);
    for (Index n = 0; n <= 37; ++n) {
      std::vector<double> e(static_cast<std::size_t>(n)), row(e.size(), 0.0), x(e.size());
      for (std::size_t i = 0; i < e.size(); ++i) {
        const double sign = i % 2 == 0 ? 1.0 : -1.0;
        x[i] = i % 3 == 0 ? arg(rng) : sign * std::pow(10.0, log_tiny(rng));
        e[i] = x[i];
      }
      detail::expm1_of_sum_inplace(e.data(), row.data(), 0.0, n, path);
      for (std::size_t i = 0; i < e.size(); ++i)
        ASSERT_NEAR(e[i], std::expm1(x[i]), 4 * kEps * std::abs(std::expm1(x[i])))
            << name << " n " << n << " x " << x[i];
    }
    double clamped[4] = {-1e4, 1e4, 0.0, -0.0};
    detail::expm1_shifted_inplace(clamped, 0.0, 4, path);
    EXPECT_EQ(clamped[0], -1.0) << name;
    EXPECT_NEAR(clamped[1], std::expm1(detail::kExpm1Highest),
                4 * kEps * std::expm1(detail::kExpm1Highest))
        << name;
    EXPECT_EQ(clamped[2], 0.0) << name;
    EXPECT_EQ(clamped[3], 0.0) << name;
  }
}

// ---------------------------------------------------------------------------------------------
// Automatic differentiation through the exact moments (for the Ipopt reference): the AD
// derivative of μz, Σz, Σwz w.r.t. μw (and one symmetric direction of Σw) against central
// finite differences of the double evaluator (truncation O(h²) ≈ 1e-10, rounding ≈ 1e-11).
TEST(MomentEvaluator, AutoDiffDerivativesMatchFiniteDifferences) {
  using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;
  std::mt19937_64 rng(81);
  const Index dim = 3;
  const GpModel plain = random_gp_model(rng, dim, {12, 0, 6});
  const VectorXd mu = random_vector(rng, dim, 1.0);
  // Full rank: the finite differences perturb Σw(0,1), which must keep it PSD.
  const MatrixXd cov = random_covariance(rng, dim, dim, 0.4);
  const Index nder = dim + 1;  // ∂/∂μw and ∂/∂Σw(0,1) (= ∂/∂Σw(1,0))
  VectorX<AD> mu_ad(dim);
  for (Index d = 0; d < dim; ++d) mu_ad[d] = AD(mu[d], nder, d);
  MatrixX<AD> cov_ad = cov.cast<AD>();
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r) cov_ad(r, c).derivatives() = VectorXd::Zero(nder);
  cov_ad(0, 1).derivatives()[dim] = 1;
  cov_ad(1, 0).derivatives()[dim] = 1;

  // With a prior mean and output scale as well (the derivatives scale with s, s²).
  const GpModel scaled = test::with_scalings(plain, kScalings);
  for (const GpModel* model : {&plain, &scaled}) {
    const GpModelTpl<AD> model_ad = model->cast<AD>();
    MomentEvaluator ev(*model, Noise::include);
    MomentEvaluatorTpl<AD> ev_ad(model_ad, Noise::include);
    for (MomentMethod m :
         {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
      MomentsTpl<AD> r = ev_ad.make_result();
      ASSERT_EQ(ev_ad.evaluate(m, mu_ad, cov_ad, r), MomentStatus::success);
      const Moments value = evaluate_or_fail(ev, m, mu, cov);
      auto der = [&](const AD& x, Index k) {
        return x.derivatives().size() == 0 ? 0.0 : x.derivatives()[k];
      };
      for (Index k = 0; k < nder; ++k) {
        if (k == dim && m == MomentMethod::mean_equivalent) continue;  // does not depend on Σw
        const double h = 1e-5;
        VectorXd mu_up = mu, mu_down = mu;
        MatrixXd cov_up = cov, cov_down = cov;
        if (k < dim) {
          mu_up[k] += h;
          mu_down[k] -= h;
        } else {
          cov_up(0, 1) += h, cov_up(1, 0) += h, cov_down(0, 1) -= h, cov_down(1, 0) -= h;
        }
        const Moments up = evaluate_or_fail(ev, m, mu_up, cov_up);
        const Moments down = evaluate_or_fail(ev, m, mu_down, cov_down);
        // The tolerances are those of the normalised g, in the units of z (si, si sj).
        auto scale = [&](Index i) { return model->output(i).output_scale(); };
        for (Index i = 0; i < 3; ++i) {
          EXPECT_NEAR(r.mean[i].value(), value.mean[i], 1e-13);
          EXPECT_NEAR(der(r.mean[i], k), (up.mean[i] - down.mean[i]) / (2 * h), 1e-7 * scale(i))
              << "method " << static_cast<int>(m) << " mean " << i << " direction " << k;
          for (Index j = 0; j < 3; ++j)
            EXPECT_NEAR(der(r.cov(i, j), k), (up.cov(i, j) - down.cov(i, j)) / (2 * h),
                        1e-7 * scale(i) * scale(j))
                << "method " << static_cast<int>(m) << " cov " << i << j << " direction " << k;
          for (Index d = 0; d < dim; ++d)
            EXPECT_NEAR(der(r.cross_cov(d, i), k),
                        (up.cross_cov(d, i) - down.cross_cov(d, i)) / (2 * h), 1e-7 * scale(i))
                << "method " << static_cast<int>(m) << " cross " << d << i << " direction " << k;
        }
      }
    }
  }
}

// First-order AD scalars take the posterior at μw from double with chained derivatives
// (∇μ, ∇²μ, ∇σ²: see MomentEvaluatorTpl). Independent reference: the same Taylor moments (9)
// with the posterior run on AD scalars through the double GP's own templated methods
// (GpOutput::mean_and_gradient, ::variance), at a QArm-like size (D = 10, 12 derivative
// directions, Σw carrying derivatives too). Both are exact to rounding: values and
// derivatives agree to 1e-10 relative (each sums ≤ 60 terms of size ≲ σg²|β|/ℓ²).
TEST(MomentEvaluator, ChainedPosteriorMatchesAutoDiffThroughTheGp) {
  using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;
  std::mt19937_64 rng(83);
  const Index dim = 10, ns = 12;
  const GpModel plain = random_gp_model(rng, dim, {60, 15, 40});
  const VectorXd mu = random_vector(rng, dim, 1.0);
  const MatrixXd cov = random_covariance(rng, dim, 4, 0.3);
  const MatrixXd mu_dot = MatrixXd::Random(dim, ns);  // Eigen's Random: fixed sequence
  const MatrixXd cov_dot = random_covariance(rng, dim, 3, 0.2);
  VectorX<AD> mu_ad(dim);
  MatrixX<AD> cov_ad(dim, dim);
  for (Index d = 0; d < dim; ++d) mu_ad[d] = AD(mu[d], VectorXd(mu_dot.row(d).transpose()));
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r) {
      cov_ad(r, c) = AD(cov(r, c), VectorXd::Zero(ns));
      cov_ad(r, c).derivatives()[ns - 1] = cov_dot(r, c);  // one direction moves Σw as well
    }
  auto close = [](const AD& got, const AD& want, const std::string& what) {
    EXPECT_NEAR(got.value(), want.value(), 1e-10 * (1 + std::abs(want.value()))) << what;
    // An empty derivative vector is a constant: zeros.
    auto der = [&](const AD& x, Index k) {
      return x.derivatives().size() ? x.derivatives()[k] : 0.0;
    };
    const double scale = want.derivatives().size() ? want.derivatives().cwiseAbs().maxCoeff() : 0;
    for (Index k = 0; k < ns; ++k)
      EXPECT_NEAR(der(got, k), der(want, k), 1e-10 * (1 + scale)) << what << " direction " << k;
  };
  // With a prior mean and output scale as well: the chained expansion maps them itself.
  const GpModel scaled = test::with_scalings(plain, kScalings);
  for (const GpModel* model_ptr : {&plain, &scaled}) {
    const GpModel& model = *model_ptr;
    const GpModelTpl<AD> model_ad = model.cast<AD>();
    MomentEvaluatorTpl<AD> ev_ad(model_ad);
    for (MomentMethod m : {MomentMethod::mean_equivalent, MomentMethod::taylor}) {
      MomentsTpl<AD> r = ev_ad.make_result();
      ASSERT_EQ(ev_ad.evaluate(m, mu_ad, cov_ad, r), MomentStatus::success);
      MatrixX<AD> jt(dim, 3);
      VectorX<AD> variance(3), mean(3);
      for (Index i = 0; i < 3; ++i) {
        VectorX<AD> grad(dim);
        mean[i] = model.output(i).mean_and_gradient(mu_ad, grad);
        jt.col(i) = grad;
        variance[i] = model.output(i).variance(mu_ad, Noise::exclude);
      }
      const bool taylor = m == MomentMethod::taylor;
      const std::string name = taylor ? "taylor " : "mean-equivalent ";
      for (Index i = 0; i < 3; ++i) {
        close(r.mean[i], mean[i], name + "mean " + std::to_string(i));
        for (Index j = 0; j < 3; ++j) {
          AD want = i == j ? variance[i] : AD(0.0, VectorXd::Zero(ns));
          if (taylor) want += (jt.col(i).transpose() * cov_ad * jt.col(j)).value();
          close(r.cov(i, j), want, name + "cov " + std::to_string(i) + std::to_string(j));
        }
        if (!taylor) continue;
        for (Index d = 0; d < dim; ++d) {
          close(r.cross_gain(d, i), jt(d, i), name + "gain " + std::to_string(d));
          close(r.cross_cov(d, i), (cov_ad.row(d) * jt.col(i)).value(), name + "cross");
        }
      }
    }
  }
}

// At Σw = 0 the derivatives w.r.t. Σw must be those of (10), not of the posterior shortcut:
// ∂μz/∂Σw = ½∇²μ ≠ 0. Σw = t·E with E PSD, one-sided second-order differences in t ≥ 0
// (f'(0) ≈ (−3f(0) + 4f(h) − f(2h))/2h, error O(h²) ≈ 1e-8, rounding ε/h ≈ 1e-12).
TEST(MomentEvaluator, AutoDiffDerivativeAtZeroCovarianceIsThatOfExactMoments) {
  using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;
  std::mt19937_64 rng(82);
  const Index dim = 3;
  const GpModel model = random_gp_model(rng, dim, {14, 6});
  const GpModelTpl<AD> model_ad = model.cast<AD>();
  const VectorXd mu = random_vector(rng, dim, 1.0);
  const MatrixXd dir = random_covariance(rng, dim, 2, 0.5);  // E, PSD of rank 2
  MatrixX<AD> cov_ad(dim, dim);
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r) cov_ad(r, c) = AD(0.0, VectorXd::Constant(1, dir(r, c)));
  const VectorX<AD> mu_ad = mu.cast<AD>();
  MomentEvaluatorTpl<AD> ev_ad(model_ad);
  MomentEvaluator ev(model);
  MomentsTpl<AD> r = ev_ad.make_result();
  ASSERT_EQ(ev_ad.evaluate(MomentMethod::exact, mu_ad, cov_ad, r), MomentStatus::success);
  const double h = 1e-4;
  const Moments f0 = evaluate_or_fail(ev, MomentMethod::exact, mu, MatrixXd::Zero(dim, dim));
  const Moments f1 = evaluate_or_fail(ev, MomentMethod::exact, mu, h * dir);
  const Moments f2 = evaluate_or_fail(ev, MomentMethod::exact, mu, 2 * h * dir);
  auto der = [](const AD& x) { return x.derivatives().size() == 0 ? 0.0 : x.derivatives()[0]; };
  for (Index i = 0; i < 2; ++i) {
    EXPECT_NEAR(r.mean[i].value(), f0.mean[i], 1e-14);
    const double fd_mean = (-3 * f0.mean[i] + 4 * f1.mean[i] - f2.mean[i]) / (2 * h);
    EXPECT_NEAR(der(r.mean[i]), fd_mean, 1e-6);
    EXPECT_GT(std::abs(fd_mean), 1e-3);  // the shortcut would give 0
    for (Index j = 0; j < 2; ++j)
      EXPECT_NEAR(der(r.cov(i, j)), (-3 * f0.cov(i, j) + 4 * f1.cov(i, j) - f2.cov(i, j)) / (2 * h),
                  1e-6);
  }
}

// ---------------------------------------------------------------------------------------------
// Ill-conditioned but legitimate models: dense data, long lengthscales, σv²/σg² from 1e-4 to
// 1e-10, so cond(K) ≈ N σg²/σv² reaches 1e12. (10b,c) written as σg² − Tr(K⁻¹Q) + βᵀQβ − μ²
// subtract terms of size σg² with errors of ε·cond(K)·σg² and keep no digit there; the form
// σg² − qᵀK⁻¹q − sum((Q − qqᵀ) ∘ (K⁻¹ − ββᵀ)) keeps them (docs/method.md §3). Checked on every
// SIMD path and for an AD scalar against (a) the limit Σw → 0, the posterior at μw, (b) Monte
// Carlo of the model's own predictive, (c) PSD of Σz.
struct IllConditionedCase {
  const char* name;
  Index dim;
  Index points;
  double noise_ratio;  // σv / σg
  std::uint64_t seed;
};

void PrintTo(const IllConditionedCase& c, std::ostream* os) { *os << c.name; }

GpModel ill_conditioned_model(const IllConditionedCase& c) {
  std::mt19937_64 rng(c.seed);
  RandomGpSettings s;
  s.signal_std_min = 20, s.signal_std_max = 40;
  s.lengthscale_min = 1.5, s.lengthscale_max = 3;
  s.noise_std_min = s.noise_std_max = 30 * c.noise_ratio;
  const GpOutput a = test::random_gp_output(rng, c.dim, c.points, s);
  const GpOutput b = test::random_gp_output(rng, c.dim, c.points / 2, s);
  return GpModel({a, b});
}

class IllConditionedModel : public ::testing::TestWithParam<IllConditionedCase> {};

std::vector<SimdPath> supported_paths() {
  std::vector<SimdPath> paths;
  for (SimdPath p : {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512})
    if (simd_path_supported(p)) paths.push_back(p);
  return paths;
}

// (a) At Σw = 1e-14·I the moments are the first-order (Taylor) ones — the posterior at μw
// plus JΣwJᵀ — up to the curvature term ½Tr(∇²σ² Σw) = O(σg²‖Σw‖/ℓ²): the variance to 1e-4
// of itself plus the rounding of the point variance, N ε σg².
TEST_P(IllConditionedModel, TinyInputCovarianceGivesThePointPosterior) {
  const IllConditionedCase& c = GetParam();
  const GpModel model = ill_conditioned_model(c);
  std::mt19937_64 rng(c.seed + 1);
  const MatrixXd cov = 1e-14 * MatrixXd::Identity(c.dim, c.dim);
  for (SimdPath path : supported_paths()) {
    MomentEvaluator ev(model);
    ev.set_simd_path(path);
    Moments out = ev.make_result(), taylor = ev.make_result();
    for (int trial = 0; trial < 5; ++trial) {
      const VectorXd mu = random_vector(rng, c.dim, 1.2);
      ASSERT_EQ(ev.evaluate(MomentMethod::taylor, mu, cov, taylor), MomentStatus::success);
      ASSERT_EQ(ev.evaluate(MomentMethod::exact, mu, cov, out), MomentStatus::success);
      for (Index i = 0; i < model.output_dim(); ++i) {
        const GpOutput& o = model.output(i);
        const double sg2 = o.hyperparameters().signal_variance();
        const double ell = o.hyperparameters().lengthscales.minCoeff();
        const double curvature = 10 * 1e-14 * sg2 / (ell * ell);  // ½Tr(∇²σ² Σw) at most
        const double tol = 1e-4 * taylor.cov(i, i) + 4 * double(o.size()) * kEps * sg2 + curvature;
        EXPECT_NEAR(out.cov(i, i), taylor.cov(i, i), tol)
            << "output " << i << " path " << to_string(path) << " trial " << trial;
        EXPECT_NEAR(out.mean[i], o.mean(mu), 1e-6 * sg2);
      }
      // The constant c0 of r carries an absolute rounding of about D ε, which (10c) turns
      // into D ε |μ0 μ1| (docs/method.md §3).
      const double c0_rounding = 8 * double(c.dim) * kEps * std::abs(out.mean[0] * out.mean[1]);
      EXPECT_NEAR(out.cov(0, 1), taylor.cov(0, 1), 1e-3 * std::abs(taylor.cov(0, 1)) + c0_rounding);
    }
  }
}

// (b), (c) At Σw of 1e-4 to 1e-2 of Λ the moments agree with sampling of w and of the
// posterior, and Σz is PSD.
TEST_P(IllConditionedModel, AgreesWithMonteCarloAndIsPsd) {
  const IllConditionedCase& c = GetParam();
  const GpModel model = ill_conditioned_model(c);
  std::mt19937_64 rng(c.seed + 2);
  int checked = 0, evaluations = 0;
  for (SimdPath path : supported_paths()) {
    MomentEvaluator ev(model);
    ev.set_simd_path(path);
    Moments out = ev.make_result();
    for (double sd : {0.03, 0.1, 0.3}) {
      const VectorXd mu = random_vector(rng, c.dim, 1.0);
      const MatrixXd cov = random_covariance(rng, c.dim, c.dim, sd);
      const MomentStatus status = ev.evaluate(MomentMethod::exact, mu, cov, out);
      ASSERT_TRUE(holds_moments(status)) << to_string(status);
      const double norm = out.cov.cwiseAbs().rowwise().sum().maxCoeff();
      EXPECT_GE(min_eigenvalue(out.cov), -8.0 * 2 * kEps * norm);
      EXPECT_GE(out.cov.diagonal().minCoeff(), 0.0);
      ++evaluations;
      if (status == MomentStatus::inaccurate) continue;  // flagged: no value claimed
      ++checked;
      std::mt19937_64 sampling(c.seed + 3);
      const Samples s = sample_moments(model, mu, cov, Noise::exclude, 20000, sampling);
      EXPECT_EQ(count_monte_carlo_mismatches(s, out, true), 0)
          << c.name << " path " << to_string(path) << " sd " << sd;
    }
  }
  // σv²/σg² = 1e-10 at these Σw is beyond what the (conservative) bound resolves; above it
  // at most a quarter of the evaluations may be flagged.
  if (c.noise_ratio >= 1e-4) {
    EXPECT_LE(4 * (evaluations - checked), evaluations) << "more than a quarter flagged";
  }
  RecordProperty("flagged", evaluations - checked);
  RecordProperty("evaluations", evaluations);
}

// The AD path (NL-EM's derivatives) on such a model: its values are the double path's, its
// derivatives in μw central finite differences of the double path.
TEST_P(IllConditionedModel, AutoDiffMatchesDoubleAndFiniteDifferences) {
  using AD = Eigen::AutoDiffScalar<Eigen::VectorXd>;
  const IllConditionedCase& c = GetParam();
  const GpModel model = ill_conditioned_model(c);
  const GpModelTpl<AD> model_ad = model.cast<AD>();
  std::mt19937_64 rng(c.seed + 4);
  const VectorXd mu = random_vector(rng, c.dim, 1.0);
  const MatrixXd cov = random_covariance(rng, c.dim, c.dim, 0.1);
  MomentEvaluator ev(model);
  ev.set_simd_path(SimdPath::baseline);
  MomentEvaluatorTpl<AD> ev_ad(model_ad);
  VectorX<AD> mu_ad(c.dim);
  for (Index d = 0; d < c.dim; ++d) mu_ad[d] = AD(mu[d], c.dim, d);
  const MatrixX<AD> cov_ad = cov.cast<AD>();
  MomentsTpl<AD> out_ad = ev_ad.make_result();
  const MomentStatus status_ad = ev_ad.evaluate(MomentMethod::exact, mu_ad, cov_ad, out_ad);
  Moments out = ev.make_result(), plus = ev.make_result(), minus = ev.make_result();
  const MomentStatus status = ev.evaluate(MomentMethod::exact, mu, cov, out);
  ASSERT_EQ(status_ad, status);  // the same bound on the same values
  if (status == MomentStatus::inaccurate) return;
  const double h = 3e-3;
  int checked = 0;
  for (Index d = 0; d < c.dim; ++d) {
    VectorXd up = mu, down = mu;
    up[d] += h, down[d] -= h;
    ASSERT_EQ(ev.evaluate(MomentMethod::exact, up, cov, plus), MomentStatus::success);
    ASSERT_EQ(ev.evaluate(MomentMethod::exact, down, cov, minus), MomentStatus::success);
    for (Index i = 0; i < model.output_dim(); ++i) {
      const double v = out.cov(i, i), bound = out.variance_error_bound[i];
      EXPECT_NEAR(out_ad.variance_error_bound[i], bound, 1e-9 * bound);
      const double point = 4 * double(model.output(i).size()) * kEps * v;  // the point part
      EXPECT_NEAR(out_ad.cov(i, i).value(), v, 2 * bound + point);
      if ((bound + point) / h > 1e-2 * v) continue;  // the difference quotient would be rounding
      ++checked;
      const double fd = (plus.cov(i, i) - minus.cov(i, i)) / (2 * h);
      // Truncation h² v''' ≈ 1e-5 v/ℓ³, and the rounding of the three variances over 2h.
      EXPECT_NEAR(out_ad.cov(i, i).derivatives()[d], fd,
                  1e-3 * v + 1e-3 * std::abs(fd) + 2 * (bound + point) / h)
          << "output " << i << " d " << d;
    }
  }
  if (c.noise_ratio >= 1e-4) {
    EXPECT_GT(checked, 0);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Families, IllConditionedModel,
    ::testing::Values(IllConditionedCase{"D1_noise_ratio_1em2", 1, 150, 1e-2, 71},
                      IllConditionedCase{"D1_noise_ratio_1em4", 1, 150, 1e-4, 72},
                      IllConditionedCase{"D1_noise_ratio_1em5", 1, 300, 1e-5, 73},
                      IllConditionedCase{"D3_noise_ratio_1em3", 3, 250, 1e-3, 74},
                      IllConditionedCase{"D3_noise_ratio_1em5", 3, 250, 1e-5, 75}),
    [](const ::testing::TestParamInfo<IllConditionedCase>& info) { return info.param.name; });

}  // namespace
}  // namespace gpmpc

// Sparse (inducing-point) GP outputs: the predictive against its dense formula in long double,
// the reduction to the full GP at U = X, the exact moments against Monte Carlo of the sparse
// predictive, automatic differentiation against finite differences, the model file's inducing
// form, and the refusals.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "gpmpc/gp/online.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "support/allocation_counter.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {

using Real = long double;
using MatrixL = Eigen::Matrix<Real, Eigen::Dynamic, Eigen::Dynamic>;
using VectorL = Eigen::Matrix<Real, Eigen::Dynamic, 1>;

constexpr double kEps = std::numeric_limits<double>::epsilon();

SeArdHyperparameters hyperparameters(Index dim, double signal_std, double lengthscale,
                                     double noise_std) {
  SeArdHyperparameters h;
  h.signal_std = signal_std;
  h.lengthscales = VectorXd::Constant(dim, lengthscale);
  h.noise_std = noise_std;
  return h;
}

// M random inducing inputs in [−1.5, 1.5]^D and a posterior of their values in the whitened
// form an SVGP trains: u = L v, v ~ N(a, T Tᵀ) with L the factor of Kuu + jitter, a random and
// T random lower triangular, so that m = L a and L_S = L T (the variances stay O(σg²), as a
// posterior's do).
GpOutput random_sparse_output(std::mt19937_64& rng, Index dim, Index m, double signal_std = 1.2) {
  RowMatrixX<double> u(m, dim);
  for (Index r = 0; r < m; ++r) u.row(r) = test::random_vector(rng, dim, 1.5).transpose();
  const SeArdHyperparameters h =
      hyperparameters(dim, signal_std, 1.0 * std::sqrt(double(dim)), 0.1);
  MatrixXd kuu(m, m);
  for (Index r = 0; r < m; ++r)
    for (Index c = 0; c < m; ++c) kuu(r, c) = se_ard_kernel(h, u.row(r), u.row(c));
  kuu.diagonal().array() += kInducingJitter * h.signal_variance();
  const MatrixXd l = Eigen::LLT<MatrixXd>(kuu).matrixL();
  MatrixXd t = (0.3 * test::random_normal_matrix(rng, m, m)).triangularView<Eigen::Lower>();
  t.diagonal() = t.diagonal().cwiseAbs();
  InducingPosterior posterior;
  posterior.mean = l * test::random_vector(rng, m, 1.0);
  posterior.cov_cholesky = l * t;
  return GpOutput(h, u, posterior);
}

Real kernel(const SeArdHyperparameters& h, const VectorXd& a, const VectorXd& b) {
  Real sq = 0;
  for (Index d = 0; d < a.size(); ++d) {
    const Real t = (Real(a[d]) - Real(b[d])) / Real(h.lengthscales[d]);
    sq += t * t;
  }
  return Real(h.signal_variance()) * std::exp(-sq / 2);
}

// μ(w) = kᵀKj⁻¹m, σ²(w) = κ − kᵀKj⁻¹k + kᵀKj⁻¹SKj⁻¹k, Kj = Kuu + jitter·σg²·I, in long double.
void dense_predictive(const GpOutput& o, const VectorXd& w, Real& mean, Real& variance) {
  const auto& h = o.hyperparameters();
  const Index m = o.size();
  MatrixL kuu(m, m);
  VectorL k(m);
  for (Index r = 0; r < m; ++r) {
    k[r] = kernel(h, o.inputs().row(r).transpose(), w);
    for (Index c = 0; c < m; ++c)
      kuu(r, c) = kernel(h, o.inputs().row(r).transpose(), o.inputs().row(c).transpose());
    kuu(r, r) += Real(kInducingJitter) * Real(h.signal_variance());
  }
  const InducingPosterior p = o.inducing_posterior();
  const MatrixL ls = p.cov_cholesky.cast<Real>();
  const Eigen::LLT<MatrixL> llt(kuu);
  const VectorL a = llt.solve(k);  // Kj⁻¹k
  mean = a.dot(p.mean.cast<Real>());
  const VectorL sa = ls.transpose() * a;
  variance = Real(h.signal_variance()) - k.dot(a) + sa.squaredNorm();
}

TEST(SparseOutput, PredictiveMatchesItsDenseFormula) {
  std::mt19937_64 rng(41);
  for (Index dim : {1, 3, 6}) {
    const GpOutput o = random_sparse_output(rng, dim, 25);
    ASSERT_TRUE(o.sparse());
    // The rounding of v = L⁻¹k and of the sums, amplified by cond(Kuu + jitter).
    const double sg2 = o.hyperparameters().signal_variance();
    const double tol = 10 * 25 * kEps * o.gram_condition() * sg2;
    for (int p = 0; p < 20; ++p) {
      const VectorXd w = test::random_vector(rng, dim, 2.0);
      Real mean, variance;
      dense_predictive(o, w, mean, variance);
      EXPECT_NEAR(o.mean(w), double(mean), tol) << "D = " << dim;
      EXPECT_NEAR(o.variance(w), double(std::max<Real>(variance, 0)), tol) << "D = " << dim;
    }
  }
}

// The posterior of f at X given y is a Gaussian of its own: with U = X, m = Kff(Kff + σ²I)⁻¹y
// and S = Kff − Kff(Kff + σ²I)⁻¹Kff, the sparse predictive is the full GP's, up to the jitter.
TEST(SparseOutput, ReducesToTheFullGpWhenTheInducingInputsAreTheData) {
  std::mt19937_64 rng(43);
  const Index dim = 1, n = 8;  // points a lengthscale and a half apart: cond(Kff) is small
  RowMatrixX<double> x(n, dim);
  VectorXd y(n);
  for (Index t = 0; t < n; ++t) {
    x(t, 0) = -3.5 + double(t);
    y[t] = std::sin(x(t, 0));
  }
  const GpOutput full(hyperparameters(dim, 1.0, 0.7, 0.1), x, y);
  const auto& h = full.hyperparameters();
  MatrixXd kff(n, n);
  for (Index r = 0; r < n; ++r)
    for (Index c = 0; c < n; ++c)
      kff(r, c) =
          double(kernel(h, full.inputs().row(r).transpose(), full.inputs().row(c).transpose()));
  const MatrixXd k_times_inverse = kff * full.gram_inverse();  // Kff (Kff + σ²I)⁻¹
  InducingPosterior posterior;
  posterior.mean = k_times_inverse * full.targets();
  MatrixXd s = kff - k_times_inverse * kff;
  s = 0.5 * (s + s.transpose()).eval();
  posterior.cov_cholesky = Eigen::LLT<MatrixXd>(s).matrixL();
  const GpOutput sparse(h, x, posterior);
  // A relative perturbation δ = jitter of Kuu moves the predictive by about δ·cond(Kuu) σg².
  const double tol = 10 * kInducingJitter * sparse.gram_condition() * h.signal_variance();
  ASSERT_LT(tol, 1e-3 * h.signal_variance()) << "the case must resolve the comparison";
  for (int p = 0; p < 20; ++p) {
    const VectorXd w = test::random_vector(rng, dim, 4.0);
    EXPECT_NEAR(sparse.mean(w), full.mean(w), tol);
    EXPECT_NEAR(sparse.variance(w), full.variance(w), tol);
    EXPECT_NEAR(sparse.variance(w, Noise::include), full.variance(w, Noise::include), tol);
  }
}

// Monte Carlo of the sparse predictive: w ~ N(μ, Σ), then z_i = μi(w) + σi(w) ξi.
TEST(SparseOutput, ExactMomentsMatchMonteCarloOfTheSparsePredictive) {
  std::mt19937_64 rng(47);
  const Index dim = 3;
  GpModel model({random_sparse_output(rng, dim, 20), random_sparse_output(rng, dim, 12, 0.8),
                 test::random_gp_output(rng, dim, 15)});
  const VectorXd mu = test::random_vector(rng, dim, 0.5);
  const MatrixXd cov = test::random_covariance(rng, dim, dim, 0.3);
  MomentEvaluator ev(model);
  Moments out = ev.make_result();
  ASSERT_EQ(ev.evaluate(MomentMethod::exact, mu, cov, out), MomentStatus::success);

  const Index n = 200000, nz = model.output_dim();
  const Eigen::LLT<MatrixXd> factor(cov);
  MatrixXd z(n, nz), w(n, dim);
  std::normal_distribution<double> n01(0.0, 1.0);
  for (Index s = 0; s < n; ++s) {
    VectorXd e(dim);
    for (Index d = 0; d < dim; ++d) e[d] = n01(rng);
    const VectorXd ws = mu + factor.matrixL() * e;
    w.row(s) = ws.transpose();
    for (Index i = 0; i < nz; ++i)
      z(s, i) = model.output(i).mean(ws) + std::sqrt(model.output(i).variance(ws)) * n01(rng);
  }
  const MatrixXd zc = z.rowwise() - z.colwise().mean();
  const MatrixXd wc = w.rowwise() - w.colwise().mean();
  // Five standard errors of each estimate (the CLT; the seed is fixed).
  auto expect_estimate = [&](const VectorXd& products, double value, const std::string& what) {
    const double estimate = products.sum() / double(n - 1);
    const double sd =
        std::sqrt((products.array() - products.mean()).square().sum() / double(n - 1));
    EXPECT_NEAR(value, estimate, 5 * sd / std::sqrt(double(n))) << what;
  };
  for (Index i = 0; i < nz; ++i) {
    const double sd = std::sqrt(zc.col(i).squaredNorm() / double(n - 1));
    EXPECT_NEAR(out.mean[i], z.col(i).mean(), 5 * sd / std::sqrt(double(n))) << "mean " << i;
    for (Index j = i; j < nz; ++j)
      expect_estimate(zc.col(i).cwiseProduct(zc.col(j)), out.cov(i, j),
                      "cov " + std::to_string(i) + "," + std::to_string(j));
    for (Index d = 0; d < dim; ++d)
      expect_estimate(wc.col(d).cwiseProduct(zc.col(i)), out.cross_cov(d, i),
                      "cross_cov " + std::to_string(d) + "," + std::to_string(i));
  }
}

TEST(SparseOutput, EveryMethodAgreesWithThePointPredictiveAtZeroCovariance) {
  std::mt19937_64 rng(53);
  const Index dim = 2;
  GpModel model({random_sparse_output(rng, dim, 10)});
  const VectorXd mu = test::random_vector(rng, dim, 1.0);
  MomentEvaluator ev(model);
  Moments out = ev.make_result();
  for (MomentMethod method :
       {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
    ASSERT_EQ(ev.evaluate(method, mu, MatrixXd::Zero(dim, dim), out), MomentStatus::success);
    EXPECT_DOUBLE_EQ(out.mean[0], model.output(0).mean(mu)) << int(method);
    EXPECT_NEAR(out.cov(0, 0), model.output(0).variance(mu), 1e-14) << int(method);
  }
}

TEST(SparseOutput, ExactMomentsEvaluateWithoutAllocating) {
  std::mt19937_64 rng(59);
  const Index dim = 5;
  GpModel model({random_sparse_output(rng, dim, 40), random_sparse_output(rng, dim, 20)});
  const VectorXd mu = test::random_vector(rng, dim, 0.5);
  const MatrixXd cov = test::random_covariance(rng, dim, dim, 0.2);
  MomentEvaluator ev(model);
  Moments out = ev.make_result();
  ev.evaluate(MomentMethod::exact, mu, cov, out);  // warm-up
  EXPECT_EQ(test::allocations_during([&] { ev.evaluate(MomentMethod::exact, mu, cov, out); }), 0);
}

// The AD path (the NLP's): its value is the double one and its gradient that of finite
// differences of the double exact moments.
TEST(SparseOutput, AutomaticDifferentiationMatchesFiniteDifferences) {
  std::mt19937_64 rng(61);
  const Index dim = 2;
  GpModel model({random_sparse_output(rng, dim, 12)});
  const GpModelTpl<AutoDiff> model_ad = model.cast<AutoDiff>();
  MomentEvaluator ev(model);
  MomentEvaluatorTpl<AutoDiff> ev_ad(model_ad);
  const VectorXd mu = test::random_vector(rng, dim, 0.5);
  const MatrixXd cov = test::random_covariance(rng, dim, dim, 0.2);
  for (MomentMethod method : {MomentMethod::taylor, MomentMethod::exact}) {
    VectorX<AutoDiff> mu_ad(dim);
    for (Index d = 0; d < dim; ++d) mu_ad[d] = AutoDiff(mu[d], dim, d);
    MatrixX<AutoDiff> cov_ad = cov.cast<AutoDiff>();
    MomentsTpl<AutoDiff> out_ad = ev_ad.make_result();
    ASSERT_EQ(ev_ad.evaluate(method, mu_ad, cov_ad, out_ad), MomentStatus::success);
    Moments out = ev.make_result();
    ASSERT_EQ(ev.evaluate(method, mu, cov, out), MomentStatus::success);
    // The two paths round differently (the AD one by the reference path): each within the
    // rounding of the output's variance, amplified by cond(Kuu).
    const GpOutput& o = model.output(0);
    const double noise =
        10 * double(o.size()) * kEps * o.gram_condition() * o.hyperparameters().signal_variance();
    EXPECT_NEAR(out_ad.cov(0, 0).value(), out.cov(0, 0), noise) << int(method);
    const double h = 1e-4;
    for (Index d = 0; d < dim; ++d) {
      VectorXd up = mu, down = mu;
      up[d] += h;
      down[d] -= h;
      Moments a = ev.make_result(), b = ev.make_result();
      ev.evaluate(method, up, cov, a);
      ev.evaluate(method, down, cov, b);
      // Central differences: truncation h²/6·|∂³| (|∂³| ≲ σg²/ℓ³ with ℓ ≥ 1 here), rounding
      // noise/h.
      const double tol = h * h * o.hyperparameters().signal_variance() + noise / h;
      const double fd_var = (a.cov(0, 0) - b.cov(0, 0)) / (2 * h);
      const double fd_mean = (a.mean[0] - b.mean[0]) / (2 * h);
      EXPECT_NEAR(out_ad.cov(0, 0).derivatives()[d], fd_var, tol) << int(method);
      EXPECT_NEAR(out_ad.mean[0].derivatives()[d], fd_mean, tol) << int(method);
    }
  }
}

TEST(SparseOutput, TheModelFileKeepsTheInducingForm) {
  std::mt19937_64 rng(67);
  const GpModel model({random_sparse_output(rng, 3, 7), test::random_gp_output(rng, 3, 5)});
  const std::string text = to_json(model);
  EXPECT_NE(text.find("\"inducing_cov_cholesky\""), std::string::npos);
  const GpModel loaded = from_json(text);
  EXPECT_EQ(to_json(loaded), text);
  ASSERT_TRUE(loaded.output(0).sparse());
  EXPECT_FALSE(loaded.output(1).sparse());
  for (int p = 0; p < 5; ++p) {
    const VectorXd w = test::random_vector(rng, 3, 1.5);
    for (Index i = 0; i < 2; ++i) {
      EXPECT_EQ(loaded.output(i).mean(w), model.output(i).mean(w));
      EXPECT_EQ(loaded.output(i).variance(w), model.output(i).variance(w));
    }
  }
}

std::string sparse_file(const std::string& fields) {
  return R"({"format": "gpmpc.gp/1", "input_dim": 1, "outputs": [{"kernel": "se_ard",
    "signal_std": 1, "lengthscales": [1], "noise_std": 0.1, )" +
         fields + "}]}";
}

void expect_refused(const std::string& fields, const std::string& message) {
  try {
    from_json(sparse_file(fields));
    ADD_FAILURE() << "accepted: " << fields;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
  }
}

TEST(SparseOutput, MalformedInducingFormsAreRefusedNamingTheField) {
  const std::string ok_inputs = R"("inducing_inputs": [[0], [1]], )";
  EXPECT_NO_THROW(from_json(sparse_file(
      ok_inputs +
      R"("inducing_mean": [0.5, -0.2], "inducing_cov_cholesky": [[0.1, 0], [0.02, 0.1]])")));
  expect_refused(
      ok_inputs +
          R"("inducing_mean": [0.5, -0.2], "inducing_cov_cholesky": [[0.1, 0.3], [0.02, 0.1]])",
      "inducing_cov_cholesky[0][1]: must be 0");
  expect_refused(
      ok_inputs +
          R"("inducing_mean": [0.5, -0.2], "inducing_cov_cholesky": [[-0.1, 0], [0.02, 0.1]])",
      "inducing_cov_cholesky[0][0]: the diagonal must be >= 0");
  expect_refused(
      ok_inputs + R"("inducing_mean": [0.5], "inducing_cov_cholesky": [[0.1, 0], [0.02, 0.1]])",
      "inducing_mean: expected 2 values");
  expect_refused(ok_inputs + R"("inducing_mean": [0.5, -0.2], "inducing_cov_cholesky": [[0.1, 0]])",
                 "inducing_cov_cholesky: expected 2 values");
  expect_refused(R"("inducing_inputs": [], "inducing_mean": [], "inducing_cov_cholesky": [])",
                 "inducing_inputs: needs at least one inducing input");
  expect_refused(
      ok_inputs +
          R"("inducing_mean": [0.5, -0.2], "inducing_cov_cholesky": [[0.1, 0], [0.02, 0.1]], "inputs": [], "targets": [])",
      "outputs[0].inputs: a sparse output");
  expect_refused(
      R"("inducing_inputs": [[0, 1], [1]], "inducing_mean": [0.5, -0.2], "inducing_cov_cholesky": [[0.1, 0], [0.02, 0.1]])",
      "inducing_inputs[0]: expected 1 values (input_dim)");
  expect_refused(ok_inputs + R"("inducing_mean": [0.5, -0.2])",
                 "inducing_cov_cholesky: missing field");
}

TEST(SparseOutput, RefusesWhatItCannotDo) {
  std::mt19937_64 rng(71);
  const GpOutput o = random_sparse_output(rng, 2, 6);
  OnlineSettings settings;
  settings.capacity = 20;
  try {
    OnlineGpOutput online(o, settings);
    ADD_FAILURE() << "a sparse output was accepted for online updates";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("sparse"), std::string::npos) << e.what();
  }
  GpOutput copy = o;
  EXPECT_THROW(copy.reserve(20), std::invalid_argument);
  InducingPosterior upper{VectorXd::Zero(2), MatrixXd::Identity(2, 2)};
  upper.cov_cholesky(0, 1) = 0.5;
  EXPECT_THROW(GpOutput(hyperparameters(1, 1, 1, 0.1),
                        RowMatrixX<double>::Zero(2, 1) + RowMatrixX<double>::Identity(2, 1), upper),
               std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc

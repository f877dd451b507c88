// Marginal likelihood (4), its gradient, and training on data drawn from a known GP.
#include "gpmpc/gp/training.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Dense>
#include <random>

namespace gpmpc {
namespace {

constexpr double kPi = 3.14159265358979323846;

MatrixXd se_gram(const RowMatrixX<double>& x, const SeArdHyperparameters& h) {
  const Index n = x.rows();
  MatrixXd k(n, n);
  for (Index i = 0; i < n; ++i)
    for (Index j = 0; j < n; ++j)
      k(i, j) =
          h.signal_variance() *
          std::exp(
              -0.5 *
              ((x.row(i) - x.row(j)).array() / h.lengthscales.transpose().array()).square().sum());
  return k;
}

struct GpSample {
  RowMatrixX<double> x;
  VectorXd y;
};

// y ~ N(0, K_se + σv²I) at uniform inputs in [−3, 3]^D.
GpSample draw_from_gp(const SeArdHyperparameters& h, Index n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-3, 3);
  std::normal_distribution<double> normal;
  GpSample s{RowMatrixX<double>(n, h.input_dim()), VectorXd(n)};
  for (Index i = 0; i < n; ++i)
    for (Index k = 0; k < h.input_dim(); ++k) s.x(i, k) = uniform(rng);
  MatrixXd cov = se_gram(s.x, h);
  cov.diagonal().array() += h.noise_variance();
  VectorXd xi(n);
  for (Index i = 0; i < n; ++i) xi[i] = normal(rng);
  s.y = cov.llt().matrixL() * xi;
  return s;
}

VectorXd log_params(const SeArdHyperparameters& h) {
  VectorXd t(h.input_dim() + 2);
  t << std::log(h.signal_std), h.lengthscales.array().log().matrix(), std::log(h.noise_std);
  return t;
}
SeArdHyperparameters from_log_params(const VectorXd& t) {
  const Index d = t.size() - 2;
  return {std::exp(t[0]), t.segment(1, d).array().exp().matrix(), std::exp(t[d + 1])};
}

TEST(LogMarginalLikelihood, MatchesDenseFormula) {
  const SeArdHyperparameters h{1.3, (VectorXd(3) << 0.5, 1.0, 2.0).finished(), 0.3};
  const GpSample s = draw_from_gp(h, 60, 1);
  MatrixXd k = se_gram(s.x, h);
  k.diagonal().array() += h.noise_variance();
  const double dense = -0.5 * s.y.dot(k.inverse() * s.y) - 0.5 * std::log(k.determinant()) -
                       0.5 * 60 * std::log(2 * kPi);
  EXPECT_NEAR(log_marginal_likelihood(s.x, s.y, h), dense, 1e-9 * std::abs(dense));
}

TEST(LogMarginalLikelihood, GradientMatchesCentralDifferences) {
  const SeArdHyperparameters h{0.8, (VectorXd(3) << 0.7, 1.5, 0.9).finished(), 0.2};
  const GpSample s = draw_from_gp(h, 80, 2);
  // Evaluate away from the generating point, where the gradient is far from zero.
  SeArdHyperparameters at{1.1, (VectorXd(3) << 0.5, 2.0, 1.2).finished(), 0.3};
  VectorXd grad;
  log_marginal_likelihood(s.x, s.y, at, &grad);
  const VectorXd t = log_params(at);
  const double step = 1e-5;
  for (Index j = 0; j < t.size(); ++j) {
    VectorXd tp = t, tm = t;
    tp[j] += step;
    tm[j] -= step;
    const double fd = (log_marginal_likelihood(s.x, s.y, from_log_params(tp)) -
                       log_marginal_likelihood(s.x, s.y, from_log_params(tm))) /
                      (2 * step);
    EXPECT_NEAR(grad[j], fd, 1e-6 * (1 + std::abs(fd))) << "parameter " << j;
  }
}

// Fisher information of y ~ N(0, K(θ)) in the log-parameters: Iⱼₖ = ½ tr(K⁻¹∂ⱼK K⁻¹∂ₖK).
MatrixXd fisher_information(const RowMatrixX<double>& x, const SeArdHyperparameters& h) {
  const Index n = x.rows(), d = h.input_dim();
  const MatrixXd kse = se_gram(x, h);
  MatrixXd k = kse;
  k.diagonal().array() += h.noise_variance();
  const MatrixXd kinv = k.inverse();
  std::vector<MatrixXd> dk;
  dk.push_back(2 * kse);
  for (Index m = 0; m < d; ++m) {
    MatrixXd dm(n, n);
    for (Index i = 0; i < n; ++i)
      for (Index j = 0; j < n; ++j) {
        const double r = (x(i, m) - x(j, m)) / h.lengthscales[m];
        dm(i, j) = kse(i, j) * r * r;
      }
    dk.push_back(dm);
  }
  dk.push_back(2 * h.noise_variance() * MatrixXd::Identity(n, n));
  std::vector<MatrixXd> a;
  for (const auto& m : dk) a.push_back(kinv * m);
  MatrixXd info(d + 2, d + 2);
  for (Index i = 0; i < d + 2; ++i)
    for (Index j = 0; j < d + 2; ++j)
      info(i, j) = 0.5 * (a[i].cwiseProduct(a[j].transpose())).sum();
  return info;
}

TEST(Training, RecoversKnownHyperparametersWithinTheirStandardErrors) {
  const SeArdHyperparameters truth{1.5, (VectorXd(2) << 0.7, 2.0).finished(), 0.2};
  const GpSample s = draw_from_gp(truth, 400, 3);
  TrainingSettings options;
  options.restarts = 2;
  const TrainingResult r = train_hyperparameters(s.x, s.y, options);

  // The optimiser must do at least as well as the generating hyperparameters.
  EXPECT_GE(r.log_marginal_likelihood, log_marginal_likelihood(s.x, s.y, truth) - 1e-6);
  EXPECT_NEAR(r.log_marginal_likelihood, log_marginal_likelihood(s.x, s.y, r.hyperparameters),
              1e-9 * std::abs(r.log_marginal_likelihood));
  // The ML estimate is asymptotically N(θ, I⁻¹): each log-parameter within 4 standard errors
  // (two-sided 4σ: 6e-5 per parameter under normality; the seed is fixed, so no flakiness).
  const VectorXd se = fisher_information(s.x, truth).inverse().diagonal().cwiseSqrt();
  const VectorXd err = log_params(r.hyperparameters) - log_params(truth);
  for (Index j = 0; j < err.size(); ++j)
    EXPECT_LE(std::abs(err[j]), 4 * se[j]) << "log-parameter " << j << " se " << se[j];
}

TEST(Training, SubsetOfDataAndNoiseFloor) {
  // Noise-free smooth data: without the floor the noise would collapse towards zero.
  const Index n = 300;
  RowMatrixX<double> x(n, 1);
  VectorXd y(n);
  for (Index i = 0; i < n; ++i) {
    x(i, 0) = -3 + 6.0 * double(i) / double(n - 1);
    y[i] = std::sin(x(i, 0));
  }
  TrainingSettings options;
  options.max_points = 120;
  options.min_noise_ratio = 1e-2;
  const TrainingResult r = train_hyperparameters(x, y, options);
  EXPECT_EQ(r.points_used, 120);
  const double y_std = std::sqrt((y.array() - y.mean()).square().sum() / double(n - 1));
  // The floor is relative to the subset's std, which is within a few percent of the full one.
  EXPECT_GE(r.hyperparameters.noise_std, 0.9e-2 * y_std);
  EXPECT_LE(r.hyperparameters.noise_std, 1.1e-2 * y_std);
  EXPECT_GT(r.evaluations, 0);
}

TEST(Training, RejectsBadData) {
  RowMatrixX<double> x = RowMatrixX<double>::Random(10, 2);
  VectorXd y = VectorXd::Random(10);
  EXPECT_THROW(train_hyperparameters(x, VectorXd::Random(9)), std::invalid_argument);
  VectorXd y_nan = y;
  y_nan[3] = std::nan("");
  EXPECT_THROW(train_hyperparameters(x, y_nan), std::invalid_argument);
  EXPECT_THROW(train_hyperparameters(RowMatrixX<double>(0, 2), VectorXd(0)), std::invalid_argument);
  TrainingSettings bad;
  bad.min_noise_ratio = 0;
  EXPECT_THROW(train_hyperparameters(x, y, bad), std::invalid_argument);
  const SeArdHyperparameters wrong_dim{1.0, VectorXd::Ones(3), 0.1};
  EXPECT_THROW(log_marginal_likelihood(x, y, wrong_dim), std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc

// GP posterior (5): mean, variance, gradient, validation, AD through cast().
#include <gtest/gtest.h>

#include <Eigen/Dense>
#include <random>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/gp/gp_model.hpp"

namespace gpmpc {
namespace {

GpOutput random_output(Index n, Index d, std::uint64_t seed, double noise_std = 0.1) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(0.5, 2.0);
  SeArdHyperparameters hyper{uniform(rng), VectorXd(d), noise_std};
  for (Index k = 0; k < d; ++k) hyper.lengthscales[k] = uniform(rng);
  RowMatrixX<double> x(n, d);
  VectorXd y(n);
  for (Index i = 0; i < n; ++i) {
    for (Index k = 0; k < d; ++k) x(i, k) = normal(rng);
    y[i] = std::sin(x(i, 0)) + 0.1 * normal(rng);
  }
  return GpOutput(hyper, x, y);
}

// The posterior written out with dense textbook linear algebra, independently of GpOutput.
struct DensePosterior {
  double mean, latent_variance;
};
DensePosterior dense_posterior(const GpOutput& gp, const VectorXd& w) {
  const auto& h = gp.hyperparameters();
  const Index n = gp.size();
  auto kern = [&](const VectorXd& a, const VectorXd& b) {
    return h.signal_variance() *
           std::exp(-0.5 * ((a - b).array() / h.lengthscales.array()).square().sum());
  };
  MatrixXd k(n, n);
  VectorXd ks(n);
  for (Index i = 0; i < n; ++i) {
    ks[i] = kern(gp.inputs().row(i).transpose(), w);
    for (Index j = 0; j < n; ++j)
      k(i, j) = kern(gp.inputs().row(i).transpose(), gp.inputs().row(j).transpose()) +
                (i == j ? h.noise_variance() : 0.0);
  }
  const MatrixXd kinv = k.inverse();
  return {ks.dot(kinv * gp.targets()), h.signal_variance() - ks.dot(kinv * ks)};
}

TEST(GpOutput, MatchesDenseTextbookPosterior) {
  for (Index d : {1, 3, 10}) {
    const GpOutput gp = random_output(25, d, 7 + std::uint64_t(d));
    std::mt19937_64 rng(99);
    std::normal_distribution<double> normal;
    for (int trial = 0; trial < 5; ++trial) {
      VectorXd w(d);
      for (Index k = 0; k < d; ++k) w[k] = normal(rng);
      const DensePosterior ref = dense_posterior(gp, w);
      EXPECT_NEAR(gp.mean(w), ref.mean, 1e-9 * (1 + std::abs(ref.mean)));
      EXPECT_NEAR(gp.variance(w, Noise::exclude), ref.latent_variance, 1e-9);
      EXPECT_DOUBLE_EQ(gp.variance(w, Noise::include),
                       gp.variance(w, Noise::exclude) + gp.hyperparameters().noise_variance());
    }
  }
}

TEST(GpOutput, StoredFactorsAreConsistent) {
  const GpOutput gp = random_output(30, 2, 3);
  const MatrixXd k = gp.cholesky_lower() * gp.cholesky_lower().transpose();
  EXPECT_LT((k * gp.beta() - gp.targets()).norm(), 1e-9 * gp.targets().norm());
  EXPECT_LT((k * gp.gram_inverse() - MatrixXd::Identity(30, 30)).norm(), 1e-8);
}

// cond₁(K) = ‖K‖₁‖K⁻¹‖₁ against the dense Gram matrix and its LU inverse.
TEST(GpOutput, GramConditionIsTheOneNormConditionNumberOfK) {
  for (Index d : {1, 3}) {
    const GpOutput gp = random_output(25, d, 11 + std::uint64_t(d));
    const auto& h = gp.hyperparameters();
    const Index n = gp.size();
    MatrixXd k(n, n);
    for (Index i = 0; i < n; ++i)
      for (Index j = 0; j < n; ++j)
        k(i, j) = se_ard_kernel(h, gp.inputs().row(i), gp.inputs().row(j)) +
                  (i == j ? h.noise_variance() : 0.0);
    const MatrixXd kinv = k.fullPivLu().inverse();
    const double cond =
        k.cwiseAbs().colwise().sum().maxCoeff() * kinv.cwiseAbs().colwise().sum().maxCoeff();
    EXPECT_NEAR(gp.gram_condition(), cond, 1e-6 * cond) << "D = " << d;
  }
  EXPECT_EQ(GpOutput().gram_condition(), 1.0);
}

TEST(GpOutput, GradientMatchesCentralDifferences) {
  const GpOutput gp = random_output(40, 4, 11);
  VectorXd w(4);
  w << 0.3, -0.2, 0.5, 0.1;
  VectorXd grad(4);
  const double m = gp.mean_and_gradient(w, grad);
  EXPECT_DOUBLE_EQ(m, gp.mean(w));
  const double h = 1e-6;
  for (Index k = 0; k < 4; ++k) {
    VectorXd wp = w, wm = w;
    wp[k] += h;
    wm[k] -= h;
    const double fd = (gp.mean(wp) - gp.mean(wm)) / (2 * h);
    // Central differences: truncation O(h²·f''') plus rounding O(ε|f|/h) ~ 1e-10.
    EXPECT_NEAR(grad[k], fd, 1e-7 * (1 + std::abs(fd)));
  }
}

TEST(GpOutput, AutoDiffThroughCastEqualsAnalyticGradient) {
  using AD = AutoDiff;
  const GpOutput gp = random_output(20, 3, 5);
  const GpOutputTpl<AD> gp_ad = gp.cast<AD>();
  VectorXd w(3);
  w << 0.1, 0.2, -0.4;
  const VectorX<AD> w_ad = make_autodiff_variables(w);
  const AD m = gp_ad.mean(w_ad);
  VectorXd grad(3);
  gp.mean_and_gradient(w, grad);
  EXPECT_NEAR(m.value(), gp.mean(w), 1e-13);
  EXPECT_LT((m.derivatives() - grad).norm(), 1e-12);
  // The variance differentiates too (finite differences as the reference).
  const AD v = gp_ad.variance(w_ad, Noise::exclude);
  for (Index k = 0; k < 3; ++k) {
    VectorXd wp = w, wm = w;
    wp[k] += 1e-6;
    wm[k] -= 1e-6;
    EXPECT_NEAR(v.derivatives()[k], (gp.variance(wp) - gp.variance(wm)) / 2e-6, 1e-7);
  }
}

TEST(GpOutput, EmptyDictionaryIsThePrior) {
  SeArdHyperparameters hyper{2.0, VectorXd::Ones(3), 0.5};
  const GpOutput gp(hyper, RowMatrixX<double>(0, 3), VectorXd(0));
  const VectorXd w = VectorXd::Constant(3, 0.7);
  EXPECT_EQ(gp.mean(w), 0.0);
  EXPECT_EQ(gp.variance(w, Noise::exclude), 4.0);
  EXPECT_EQ(gp.variance(w, Noise::include), 4.25);
}

TEST(GpOutput, MeanAtTheDataIsTheTargetMinusTheNoiseShare) {
  // (K_se + σv²I)β = Z gives μ(xτ) = (K_se β)τ = Zτ − σv² βτ exactly.
  const GpOutput gp = random_output(15, 2, 13, 0.3);
  const double noise_var = gp.hyperparameters().noise_variance();
  for (Index i = 0; i < gp.size(); ++i) {
    const VectorXd xi = gp.inputs().row(i).transpose();
    EXPECT_NEAR(gp.mean(xi), gp.targets()[i] - noise_var * gp.beta()[i], 1e-12);
    // And the variance there is below both the prior and the noise level.
    EXPECT_LT(gp.variance(xi), noise_var);
  }
}

TEST(GpOutput, RejectsInvalidSetupWithNamedProblem) {
  RowMatrixX<double> x = RowMatrixX<double>::Random(5, 2);
  VectorXd y = VectorXd::Random(5);
  auto message = [&](SeArdHyperparameters h, RowMatrixX<double> xx, VectorXd yy) {
    try {
      GpOutput gp(h, xx, yy);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  SeArdHyperparameters ok{1.0, VectorXd::Ones(2), 0.1};
  SeArdHyperparameters bad_ell = ok;
  bad_ell.lengthscales[1] = 0.0;
  EXPECT_NE(message(bad_ell, x, y).find("lengthscales[1]"), std::string::npos);
  SeArdHyperparameters bad_sg = ok;
  bad_sg.signal_std = -1;
  EXPECT_NE(message(bad_sg, x, y).find("signal_std"), std::string::npos);
  SeArdHyperparameters bad_noise = ok;
  bad_noise.noise_std = std::nan("");
  EXPECT_NE(message(bad_noise, x, y).find("noise_std"), std::string::npos);
  EXPECT_NE(message(ok, x, VectorXd::Random(4)).find("targets"), std::string::npos);
  EXPECT_NE(message(ok, RowMatrixX<double>::Random(5, 3), y).find("columns"), std::string::npos);
  RowMatrixX<double> x_nan = x;
  x_nan(2, 1) = std::numeric_limits<double>::infinity();
  EXPECT_NE(message(ok, x_nan, y).find("inputs"), std::string::npos);
  // Repeated inputs without noise: K is singular.
  SeArdHyperparameters noiseless = ok;
  noiseless.noise_std = 0;
  RowMatrixX<double> repeated(2, 2);
  repeated << 1, 2, 1, 2;
  EXPECT_NE(message(noiseless, repeated, VectorXd::Ones(2)).find("positive definite"),
            std::string::npos);
  // Finite values whose squares or whose factorisation overflow.
  SeArdHyperparameters huge_sg = ok, huge_noise = ok;
  huge_sg.signal_std = 2e154;
  huge_noise.noise_std = 2e154;
  EXPECT_NE(message(huge_sg, x, y).find("overflows"), std::string::npos);
  EXPECT_NE(message(huge_noise, x, y).find("overflows"), std::string::npos);
  EXPECT_NE(message(ok, x, VectorXd::Constant(5, 1e308)).find("not finite"), std::string::npos);
  EXPECT_EQ(message(ok, x, VectorXd::Constant(5, 1e300)), "no exception");
}

// ---------------------------------------------------------------------------------------------
// A prior mean m and output scale s: z = m + s·g with g the GP on the normalised targets.

GpOutput with_scaling(const GpOutput& g, OutputScaling scaling) {
  return GpOutput(g.hyperparameters(), g.inputs(), g.targets(), scaling);
}

// The definition: mean m + s·μg, gradient s·∇μg, variance s²σg² (+ s²σv²).
TEST(GpOutput, PriorMeanAndScaleShiftAndScaleThePosterior) {
  const GpOutput g = random_output(25, 3, 17);
  const double m = -2.75, s = 3.5;
  const GpOutput z = with_scaling(g, {m, s});
  EXPECT_EQ(z.prior_mean(), m);
  EXPECT_EQ(z.output_scale(), s);
  EXPECT_DOUBLE_EQ(z.noise_variance(), s * s * g.hyperparameters().noise_variance());
  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 5; ++trial) {
    VectorXd w(3);
    for (Index k = 0; k < 3; ++k) w[k] = normal(rng);
    EXPECT_DOUBLE_EQ(z.mean(w), m + s * g.mean(w));
    VectorXd grad_g(3), grad_z(3);
    EXPECT_DOUBLE_EQ(z.mean_and_gradient(w, grad_z), m + s * g.mean_and_gradient(w, grad_g));
    EXPECT_LT((grad_z - s * grad_g).norm(), 4e-16 * s * grad_g.norm());
    EXPECT_DOUBLE_EQ(z.variance(w, Noise::exclude), s * s * g.variance(w, Noise::exclude));
    EXPECT_DOUBLE_EQ(z.variance(w, Noise::include), s * s * g.variance(w, Noise::include));
  }
}

// Independently: the textbook posterior of z itself — prior N(m, s²κ), data yτ = m + s·Zτ
// with noise s²σv² — is μ = m + k'ᵀK'⁻¹(y − m), σ² = s²σg² − k'ᵀK'⁻¹k' (k' = s²k, K' = s²K).
TEST(GpOutput, ScaledOutputMatchesTheTextbookPosteriorOfTheUnnormalisedData) {
  const GpOutput g = random_output(25, 2, 19);
  const double m = 40.0, s = 0.125;
  const GpOutput z = with_scaling(g, {m, s});
  SeArdHyperparameters h = g.hyperparameters();
  h.signal_std *= s;
  h.noise_std *= s;
  const VectorXd y = (m + s * g.targets().array()).matrix();
  // dense_posterior() of the zero-mean GP on y − m with the scaled hyperparameters, plus m.
  const GpOutput centred(h, g.inputs(), (y.array() - m).matrix());
  std::mt19937_64 rng(6);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 5; ++trial) {
    const VectorXd w = VectorXd::NullaryExpr(2, [&] { return normal(rng); });
    const DensePosterior ref = dense_posterior(centred, w);
    EXPECT_NEAR(z.mean(w), m + ref.mean, 1e-9 * (s + std::abs(ref.mean)));
    EXPECT_NEAR(z.variance(w), ref.latent_variance, 1e-9 * s * s);
    EXPECT_NEAR(z.variance(w, Noise::include), ref.latent_variance + h.noise_variance(),
                1e-9 * s * s);
  }
}

TEST(GpOutput, ScaledOutputDifferentiatesThroughCast) {
  using AD = AutoDiff;
  const GpOutput z = with_scaling(random_output(20, 3, 5), {1.5, 2.0});
  const GpOutputTpl<AD> z_ad = z.cast<AD>();
  EXPECT_EQ(z_ad.prior_mean().value(), 1.5);
  EXPECT_EQ(z_ad.output_scale().value(), 2.0);
  VectorXd w(3);
  w << 0.1, 0.2, -0.4;
  const VectorX<AD> w_ad = make_autodiff_variables(w);
  const AD mean = z_ad.mean(w_ad);
  VectorXd grad(3);
  EXPECT_NEAR(mean.value(), z.mean_and_gradient(w, grad), 1e-13);
  EXPECT_LT((mean.derivatives() - grad).norm(), 1e-12);
  const AD v = z_ad.variance(w_ad, Noise::exclude);
  for (Index k = 0; k < 3; ++k) {
    VectorXd wp = w, wm = w;
    wp[k] += 1e-6;
    wm[k] -= 1e-6;
    EXPECT_NEAR(v.derivatives()[k], (z.variance(wp) - z.variance(wm)) / 2e-6, 1e-7);
  }
}

TEST(GpOutput, EmptyDictionaryWithPriorMeanAndScaleIsThePriorOfZ) {
  SeArdHyperparameters hyper{2.0, VectorXd::Ones(3), 0.5};
  const GpOutput gp(hyper, RowMatrixX<double>(0, 3), VectorXd(0), {-1.25, 3.0});
  const VectorXd w = VectorXd::Constant(3, 0.7);
  EXPECT_EQ(gp.mean(w), -1.25);
  EXPECT_EQ(gp.variance(w, Noise::exclude), 36.0);
  EXPECT_EQ(gp.variance(w, Noise::include), 38.25);
}

TEST(GpOutput, RejectsInvalidPriorMeanOrScaleWithNamedProblem) {
  const RowMatrixX<double> x = RowMatrixX<double>::Random(5, 2);
  const VectorXd y = VectorXd::Random(5);
  const SeArdHyperparameters ok{1.0, VectorXd::Ones(2), 0.1};
  auto message = [&](OutputScaling scaling) {
    try {
      GpOutput gp(ok, x, y, scaling);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_EQ(message({std::nan(""), 1.0}), "prior_mean must be finite");
  EXPECT_EQ(message({inf, 1.0}), "prior_mean must be finite");
  EXPECT_EQ(message({0.0, 0.0}), "output_scale must be finite and > 0");
  EXPECT_EQ(message({0.0, -2.0}), "output_scale must be finite and > 0");
  EXPECT_EQ(message({0.0, inf}), "output_scale must be finite and > 0");
  EXPECT_EQ(message({0.0, std::nan("")}), "output_scale must be finite and > 0");
  EXPECT_EQ(message({0.0, 1e160}), "output_scale^2 * (signal_std^2 + noise_std^2) overflows");
  EXPECT_EQ(message({-1e300, 1e100}), "no exception");
}

TEST(GpModel, OutputsMustShareTheInputDimension) {
  std::vector<GpOutput> outs{random_output(5, 2, 1), random_output(5, 3, 2)};
  EXPECT_THROW(GpModel{outs}, std::invalid_argument);
  EXPECT_THROW(GpModel{std::vector<GpOutput>{}}, std::invalid_argument);
  GpModel model({random_output(5, 2, 1), random_output(8, 2, 2)});
  EXPECT_EQ(model.output_dim(), 2);
  EXPECT_EQ(model.max_dictionary_size(), 8);
  VectorXd w = VectorXd::Zero(2), mean(2);
  model.mean(w, mean);
  EXPECT_EQ(mean[1], model.output(1).mean(w));
}

}  // namespace
}  // namespace gpmpc

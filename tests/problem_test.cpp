// The GP-MPC problem: Φ⁻¹, chance-constraint tightening (21) against Monte Carlo, cost (20),
// and setup errors.
#include "gpmpc/mpc/problem.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <random>

namespace gpmpc {
namespace {

TEST(NormalQuantile, MatchesKnownQuantilesAndInvertsPhi) {
  // Reference values of Φ⁻¹ to 16 digits (e.g. Φ(2) = 0.97724986805182079).
  EXPECT_NEAR(normal_quantile(0.975), 1.959963984540054, 1e-12);
  EXPECT_NEAR(normal_quantile(0.95), 1.6448536269514722, 1e-12);
  EXPECT_NEAR(normal_quantile(0.99), 2.3263478740408408, 1e-12);
  EXPECT_NEAR(normal_quantile(0.5), 0.0, 1e-15);
  EXPECT_NEAR(normal_quantile(0.97724986805182079), 2.0, 1e-12);
  EXPECT_NEAR(normal_quantile(1e-10), -6.3613409024040557, 1e-10);
  // Φ(Φ⁻¹(p)) = p through std::erfc, an independent implementation of Φ.
  for (double p : {1e-12, 1e-6, 0.01, 0.3, 0.7, 0.9545, 0.999999}) {
    const double x = normal_quantile(p);
    EXPECT_NEAR(0.5 * std::erfc(-x / std::sqrt(2.0)), p, 1e-15 + 1e-13 * p) << p;
  }
  EXPECT_THROW(normal_quantile(0.0), std::invalid_argument);
  EXPECT_THROW(normal_quantile(1.0), std::invalid_argument);
  EXPECT_THROW(normal_quantile(std::nan("")), std::invalid_argument);
}

TEST(ChanceConstraint, TightenedPolytopeHoldsWithTheRequestedProbability) {
  // x ~ N(μ, Σ) in R^3 with a 4-row polytope; pick μ on the tightened boundary of every row,
  // so each row's violation probability is exactly (1 − p)/4 and the joint satisfaction is
  // ≥ p (Boole). Monte Carlo must see at least p, minus a 5-standard-error binomial margin.
  MatrixXd normals(4, 3);
  normals << 1, 0, 0, 0, 1, 0, -1, -1, 0, 0.5, 0.2, 1;
  const double p = 0.9;
  ChanceConstraint c({normals, VectorXd::Constant(4, 1.0)}, p, 3, "test");
  EXPECT_NEAR(c.factor(), normal_quantile(1 - 0.1 / 4), 1e-15);
  MatrixXd sigma(3, 3);
  sigma << 0.04, 0.01, 0, 0.01, 0.09, 0.02, 0, 0.02, 0.05;
  VectorXd tightened(4);
  c.tightened_bounds(sigma, tightened);
  for (Index j = 0; j < 4; ++j)
    EXPECT_NEAR(
        tightened[j],
        1.0 - c.factor() * std::sqrt(normals.row(j).dot(sigma * normals.row(j).transpose())),
        1e-14);
  // μ with Sᵀ_j μ ≤ tightened_j for all rows (the mean of the tightened set's corner region).
  VectorXd mu(3);
  mu << tightened[0], tightened[1], 0.0;
  mu[2] = (tightened[3] - 0.5 * mu[0] - 0.2 * mu[1]);
  ASSERT_LE(-mu[0] - mu[1], tightened[2]);

  std::mt19937_64 rng(5);
  std::normal_distribution<double> normal;
  const MatrixXd l = sigma.llt().matrixL();
  const Index n = 200000;
  Index inside = 0, row0_violated = 0;
  for (Index m = 0; m < n; ++m) {
    const VectorXd x = mu + l * VectorXd::NullaryExpr(3, [&] { return normal(rng); });
    const VectorXd sx = normals * x;
    inside += (sx.array() <= 1.0).all() ? 1 : 0;
    row0_violated += sx[0] > 1.0 ? 1 : 0;
  }
  const double freq = double(inside) / double(n);
  const double se = std::sqrt(p * (1 - p) / double(n));
  EXPECT_GE(freq, p - 5 * se);
  // A tight row alone is violated with probability exactly (1 − p)/4 = 0.025, which also caps
  // the joint satisfaction at 0.975.
  const double share = (1 - p) / 4, se_share = std::sqrt(share * (1 - share) / double(n));
  EXPECT_NEAR(double(row0_violated) / double(n), share, 5 * se_share);
  EXPECT_LE(freq, 1 - share + 5 * se_share);
}

struct TinySystem {
  NominalDynamics dynamics{2, 1, [](const auto& x, const auto& u, auto& xn) {
                             xn[0] = x[0] + 0.1 * x[1];
                             xn[1] = x[1] + 0.1 * u[0];
                           }};
};

TEST(MpcProblem, CostMatchesItsDefinition) {
  TinySystem tiny;
  GpSystem system(tiny.dynamics);
  MatrixXd k(1, 2);
  k << 1.0, 2.0;
  system.set_feedback_gain(k).set_process_noise(0.01 * MatrixXd::Identity(2, 2));
  MpcProblem problem(system, 3);
  MatrixXd q(2, 2);
  q << 2, 0.5, 0.5, 1;
  problem.set_weights(q, MatrixXd::Constant(1, 1, 0.3));
  Propagator propagator(system, 3);
  Trajectory t = propagator.make_trajectory();
  const MatrixXd inputs = (MatrixXd(1, 3) << 0.5, -0.2, 0.1).finished();
  ASSERT_EQ(propagator.propagate(MomentMethod::exact, VectorXd::Ones(2), inputs, t),
            PropagationStatus::success);
  const MatrixXd reference = MatrixXd::Constant(2, 3, 0.7);
  double expected = 0, traces = 0;
  for (Index i = 1; i <= 3; ++i) {
    const VectorXd e = reference.col(i - 1) - t.state_mean[std::size_t(i)];
    expected += e.dot(q * e);
    traces += (q * t.state_cov[std::size_t(i)]).trace();
  }
  for (Index i = 0; i < 3; ++i) {
    expected += 0.3 * inputs(0, i) * inputs(0, i);
    traces += 0.3 * (k * t.state_cov[std::size_t(i)] * k.transpose())(0, 0);
  }
  EXPECT_GT(traces, 0);
  EXPECT_NEAR(problem.cost(t, reference), expected + traces, 1e-13);
  problem.set_variance_cost(false);
  EXPECT_NEAR(problem.cost(t, reference), expected, 1e-13);
}

TEST(MpcProblem, BadSetupIsReportedClearly) {
  TinySystem tiny;
  GpSystem system(tiny.dynamics);
  MpcProblem problem(system, 5);
  auto message = [](auto&& make) {
    try {
      make();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(message([&] {
              problem.set_weights(MatrixXd::Identity(2, 2), MatrixXd::Zero(1, 1));
            }).find("R is not positive definite"),
            std::string::npos);
  EXPECT_NE(message([&] {
              problem.set_weights(-MatrixXd::Identity(2, 2), MatrixXd::Identity(1, 1));
            }).find("Q is not positive semi-definite"),
            std::string::npos);
  EXPECT_NE(message([&] {
              problem.set_weights((MatrixXd(2, 2) << 1, 2, 0, 1).finished(),
                                  MatrixXd::Identity(1, 1));
            }).find("Q is not symmetric"),
            std::string::npos);
  EXPECT_NE(message([&] {
              Polytope::box(VectorXd::Constant(1, 2.0), VectorXd::Constant(1, 1.0));
            }).find("infeasible"),
            std::string::npos);
  EXPECT_NE(message([&] {
              problem.set_input_constraints(
                  Polytope::box(VectorXd::Constant(1, -1.0), VectorXd::Constant(1, 1.0)), 1.0);
            }).find("probability"),
            std::string::npos);
  EXPECT_NE(message([&] {
              problem.set_state_constraints(
                  Polytope::box(VectorXd::Constant(1, -1.0), VectorXd::Constant(1, 1.0)), 0.9);
            }).find("state constraints: normals have 1 columns, expected 2"),
            std::string::npos);
  MatrixXd reference = MatrixXd::Zero(2, 5);
  EXPECT_NO_THROW(problem.validate_reference(reference));
  reference(1, 3) = std::nan("");
  EXPECT_NE(message([&] { problem.validate_reference(reference); }).find("NaN"), std::string::npos);
  EXPECT_THROW(problem.validate_reference(MatrixXd::Zero(2, 4)), std::invalid_argument);
}

// The box −1 ≤ v ≤ 3 (half-width 2) under a variance that would back each side off by
// 2·10 = 20: each back-off is capped at 0.9 · 2, leaving [0.8, 1.2] (10 % of the width),
// and the cap is reported; a small variance is tightened by (21) as before.
TEST(ChanceConstraint, BackoffIsCappedSoTheBoxCannotEmpty) {
  MatrixXd normals(3, 1);
  normals << 1, -1, 2;  // v ≤ 3, −v ≤ 1, 2v ≤ 10 (no opposite row of its own scale needed)
  const VectorXd bounds = (VectorXd(3) << 3, 1, 10).finished();
  const ChanceConstraint c({normals, bounds}, 0.9545, 1, "test");
  EXPECT_NEAR(c.backoff_cap(0), 1.8, 1e-15);
  EXPECT_NEAR(c.backoff_cap(1), 1.8, 1e-15);
  // Row 2 bounds v ≤ 5 against v ≥ −1: half-width 3, in the row's units 2 · 0.9 · 3.
  EXPECT_NEAR(c.backoff_cap(2), 5.4, 1e-15);
  const MatrixXd large = MatrixXd::Constant(1, 1, 100.0), small = MatrixXd::Constant(1, 1, 0.01);
  bool capped = false;
  EXPECT_NEAR(c.tightened_bound(0, large, &capped), 3 - 1.8, 1e-15);
  EXPECT_TRUE(capped);
  EXPECT_NEAR(c.tightened_bound(1, large, &capped), 1 - 1.8, 1e-15);
  EXPECT_TRUE(capped);
  EXPECT_NEAR(c.tightened_bound(0, small, &capped), 3 - c.factor() * 0.1, 1e-15);
  EXPECT_FALSE(capped);
  VectorXd out(3);
  EXPECT_TRUE(c.tightened_bounds(large, out));
  EXPECT_LT(-out[1], out[0]);  // lower 0.8 < upper 1.2: never empty
  EXPECT_FALSE(c.tightened_bounds(small, out));
  // A row without an opposite side is never capped.
  const ChanceConstraint one_sided({MatrixXd::Ones(1, 1), VectorXd::Ones(1)}, 0.9, 1, "test");
  EXPECT_EQ(one_sided.backoff_cap(0), std::numeric_limits<double>::infinity());
  EXPECT_THROW(ChanceConstraint({normals, bounds}, 0.9, 1, "test", 1.0), std::invalid_argument);
}

TEST(SoftPenalty, ValidateNamesTheProblem) {
  EXPECT_NO_THROW(SoftPenalty::uniform(2, 1.0, 0.1).validate(2, "x"));
  EXPECT_THROW(SoftPenalty::uniform(2, 1.0, 0.1).validate(3, "x"), std::invalid_argument);
  EXPECT_THROW(SoftPenalty::uniform(2, -1.0, 0.1).validate(2, "x"), std::invalid_argument);
  EXPECT_THROW(SoftPenalty::uniform(2, 1.0, 0.0).validate(2, "x"), std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc

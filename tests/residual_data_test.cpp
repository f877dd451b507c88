// Residual training data (model/residual_data.hpp): the targets recover a known learned term
// exactly, the unexplained part matches its closed form, a non-injective Bd is refused, bad
// transitions are reported, and one sample allocates nothing.
#include "gpmpc/model/residual_data.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "support/allocation_counter.hpp"

namespace gpmpc {
namespace {

constexpr double kTs = 0.05;

// A pendulum-like nominal model with sin: x+ = (x1 + Ts x2, x2 + Ts (−sin x1 + u)).
NominalDynamics pendulum() {
  return NominalDynamics(2, 1, [](const auto& x, const auto& u, auto& xn) {
    using std::sin;
    xn[0] = x[0] + kTs * x[1];
    xn[1] = x[1] + kTs * (-sin(x[0]) + u[0]);
  });
}

// The learned term the plant adds: g(v, u) = −0.8 tanh(3v) + 0.1 u, on w̃ = (x2, u).
double friction(double v, double u) { return -0.8 * std::tanh(3 * v) + 0.1 * u; }

const MatrixXd kBd = (MatrixXd(2, 1) << 0.0, kTs).finished();
const MatrixXd kSelection = (MatrixXd(2, 3) << 0, 1, 0, 0, 0, 1).finished();

// A trajectory of the true plant x+ = f(x, u) + Bd g(S (x, u)) under random inputs.
void simulate(Index n, MatrixXd& states, MatrixXd& inputs) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> input(-3.0, 3.0);
  NominalDynamics f = pendulum();
  states.resize(2, n + 1);
  inputs.resize(1, n);
  states.col(0) << 0.3, -0.2;
  VectorXd x(2), u(1), xn(2);
  for (Index k = 0; k < n; ++k) {
    x = states.col(k);
    u[0] = input(rng);
    f.evaluate(x, u, xn);
    xn += kBd * friction(x[1], u[0]);
    inputs.col(k) = u;
    states.col(k + 1) = xn;
  }
}

TEST(ResidualData, TargetsRecoverTheLearnedTermOfTheTruePlant) {
  MatrixXd states, inputs;
  simulate(200, states, inputs);
  const ResidualData data = residual_training_data(pendulum(), kBd, kSelection, states, inputs);
  ASSERT_EQ(data.inputs.rows(), 200);
  ASSERT_EQ(data.inputs.cols(), 2);
  ASSERT_EQ(data.targets.cols(), 1);
  for (Index k = 0; k < 200; ++k) {
    EXPECT_EQ(data.inputs(k, 0), states(1, k));
    EXPECT_EQ(data.inputs(k, 1), inputs(0, k));
    // Round-off of x+ − f at |x| ~ 1 divided by Ts: a few 1e-15 / 0.05.
    EXPECT_NEAR(data.targets(k, 0), friction(states(1, k), inputs(0, k)), 1e-12) << "k = " << k;
    EXPECT_LT(data.unexplained_fraction[k], 1e-10);
  }
}

TEST(ResidualData, PartOutsideTheRangeOfBdIsReportedAndDropped) {
  // r = x+ − f = (a, b): Bd = (0, Ts) explains b only; z = b / Ts, unexplained |a| / ‖r‖.
  ResidualMap map(pendulum(), kBd, kSelection);
  const VectorXd x = (VectorXd(2) << 0.4, 1.0).finished(), u = VectorXd::Constant(1, 0.5);
  VectorXd f(2);
  pendulum().evaluate(x, u, f);
  const double a = 0.03, b = -0.04;
  const VectorXd next = f + (VectorXd(2) << a, b).finished();
  VectorXd w(2), z(1);
  ASSERT_TRUE(map.sample(x, u, next, w, z));
  EXPECT_NEAR(z[0], b / kTs, 1e-12);
  EXPECT_NEAR(map.unexplained_fraction(), std::abs(a) / std::hypot(a, b), 1e-12);
}

TEST(ResidualData, PseudoInverseOfATallBdIsTheLeastSquaresInverse) {
  // Bd with two independent columns in R³: Bd⁺ Bd = I, and Bd⁺ r minimises ‖Bd z − r‖.
  NominalDynamics zero(3, 1, [](const auto&, const auto&, auto& xn) { xn.setZero(); });
  const MatrixXd bd = (MatrixXd(3, 2) << 1, 0, 1, 1, 0, 2).finished();
  ResidualMap map(zero, bd, MatrixXd::Identity(1, 4));
  EXPECT_LT((map.pseudo_inverse() * bd - MatrixXd::Identity(2, 2)).cwiseAbs().maxCoeff(), 1e-14);
  const VectorXd r = (VectorXd(3) << 0.3, -1.0, 2.0).finished();
  const VectorXd normal_equations = (bd.transpose() * bd).ldlt().solve(bd.transpose() * r);
  VectorXd w(1), z(2);
  ASSERT_TRUE(map.sample(VectorXd::Zero(3), VectorXd::Zero(1), r, w, z));
  EXPECT_LT((z - normal_equations).cwiseAbs().maxCoeff(), 1e-13);
}

TEST(ResidualData, NonInjectiveBdIsRefusedWithItsRank) {
  const MatrixXd bd = (MatrixXd(2, 2) << 0.0, 0.0, kTs, 2 * kTs).finished();
  try {
    ResidualMap map(pendulum(), bd, MatrixXd::Identity(1, 3));
    FAIL() << "a rank-1 Bd with two outputs was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rank 1 < nz = 2"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ResidualMap(pendulum(), MatrixXd::Zero(3, 1), kSelection), std::invalid_argument);
  EXPECT_THROW(ResidualMap(pendulum(), kBd, MatrixXd::Identity(2, 2)), std::invalid_argument);
}

TEST(ResidualData, NonFiniteTransitionIsRejectedAndNamed) {
  MatrixXd states, inputs;
  simulate(10, states, inputs);
  ResidualMap map(pendulum(), kBd, kSelection);
  VectorXd w = VectorXd::Constant(2, 7.0), z = VectorXd::Constant(1, 7.0);
  VectorXd bad = states.col(4);
  bad[1] = std::nan("");
  EXPECT_FALSE(map.sample(states.col(3), inputs.col(3), bad, w, z));
  EXPECT_EQ(w, VectorXd::Constant(2, 7.0));  // untouched
  EXPECT_EQ(z, VectorXd::Constant(1, 7.0));
  EXPECT_FALSE(map.sample(states.col(3), VectorXd::Zero(2), states.col(4), w, z));  // size
  states(1, 4) = INFINITY;
  try {
    residual_training_data(map, states, inputs);
    FAIL() << "a non-finite transition was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("k = 3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(residual_training_data(map, states.leftCols(10), inputs), std::invalid_argument);
}

TEST(ResidualData, OneSampleDoesNotAllocate) {
  MatrixXd states, inputs;
  simulate(3, states, inputs);
  ResidualMap map(pendulum(), kBd, kSelection);
  VectorXd w(2), z(1);
  map.sample(states.col(0), inputs.col(0), states.col(1), w, z);  // warm-up
  const long n = test::allocations_during(
      [&] { map.sample(states.col(1), inputs.col(1), states.col(2), w, z); });
  EXPECT_EQ(n, 0);
}

}  // namespace
}  // namespace gpmpc

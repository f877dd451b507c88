// The NMPC program (22): exact first derivatives (AD + forward sensitivities) against central
// finite differences, for Taylor and exact moments.
#include <gtest/gtest.h>

#include <random>

#include <Eigen/Eigenvalues>

#include "gpmpc/mpc/nlp.hpp"
#include "support/mpc_setups.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

class NlpDerivatives : public ::testing::TestWithParam<MomentMethod> {};

TEST_P(NlpDerivatives, GradientAndJacobianMatchCentralDifferences) {
  const Index np = 6;
  VanDerPolSetup setup(11, np);
  GpMpcNlp nlp(setup.problem, GetParam());
  MatrixXd reference(2, np);
  for (Index i = 0; i < np; ++i) reference.col(i) << std::sin(0.4 * double(i)), 0.3;
  nlp.set_data((VectorXd(2) << 0.5, -0.3).finished(), reference);

  std::mt19937_64 rng(3);
  const VectorXd u = random_vector(rng, np, 1.0);
  double cost = 0;
  VectorXd grad, g;
  MatrixXd jac;
  ASSERT_EQ(nlp.evaluate(u, cost, &grad, &g, &jac), PropagationStatus::success);
  ASSERT_EQ(g.size(), np * (2 + 2));

  const double h = 1e-6;
  for (Index k = 0; k < u.size(); ++k) {
    VectorXd up = u, um = u, gp_, gm;
    up[k] += h;
    um[k] -= h;
    double cp = 0, cm = 0;
    ASSERT_EQ(nlp.evaluate(up, cp, nullptr, &gp_), PropagationStatus::success);
    ASSERT_EQ(nlp.evaluate(um, cm, nullptr, &gm), PropagationStatus::success);
    // Central differences: O(h²) truncation + O(ε·|f|/h) rounding, ~1e-9 relative here.
    const double fd = (cp - cm) / (2 * h);
    EXPECT_NEAR(grad[k], fd, 1e-6 * (1 + std::abs(fd))) << "cost, variable " << k;
    const VectorXd fd_g = (gp_ - gm) / (2 * h);
    for (Index r = 0; r < g.size(); ++r)
      EXPECT_NEAR(jac(r, k), fd_g[r], 1e-6 * (1 + std::abs(fd_g[r])))
          << "constraint row " << r << ", variable " << k;
  }
  // The value of evaluate() is the propagated cost.
  double again = 0;
  nlp.evaluate(u, again);
  EXPECT_EQ(again, cost);
}

INSTANTIATE_TEST_SUITE_P(Methods, NlpDerivatives,
                         ::testing::Values(MomentMethod::taylor, MomentMethod::exact,
                                           MomentMethod::mean_equivalent));


TEST(NlpGaussNewton, IsTheExactHessianOfALinearTrackingProblem) {
  // Without GP the mean dynamics are linear in U and the cost (20) is quadratic, so the
  // Gauss–Newton Hessian must equal the Hessian of the condensed QP built from the batch form.
  LinearCase c;
  GpMpcNlp nlp(c.problem, MomentMethod::exact);
  nlp.set_data(c.x0, c.reference);
  std::mt19937_64 rng(5);
  const VectorXd u = random_vector(rng, c.np, 1.0);
  double cost = 0;
  VectorXd grad;
  ASSERT_EQ(nlp.evaluate(u, cost, &grad), PropagationStatus::success);
  MatrixXd gn, h;
  VectorXd lin;
  nlp.gauss_newton_hessian(gn);
  c.condensed(h, lin);
  EXPECT_LT((gn - h).cwiseAbs().maxCoeff(), 1e-10 * h.cwiseAbs().maxCoeff());
  EXPECT_LT((grad - (h * u - lin)).cwiseAbs().maxCoeff(), 1e-9 * lin.cwiseAbs().maxCoeff());
}

TEST(NlpGaussNewton, IsSymmetricPositiveDefiniteOnTheGpProblem) {
  VanDerPolSetup setup(11, 8);
  GpMpcNlp nlp(setup.problem, MomentMethod::exact);
  nlp.set_data((VectorXd(2) << 0.5, -0.3).finished(), MatrixXd::Ones(2, 8));
  std::mt19937_64 rng(6);
  double cost = 0;
  VectorXd grad;
  ASSERT_EQ(nlp.evaluate(random_vector(rng, 8, 1.0), cost, &grad), PropagationStatus::success);
  MatrixXd gn;
  nlp.gauss_newton_hessian(gn);
  EXPECT_LT((gn - gn.transpose()).cwiseAbs().maxCoeff(), 1e-12 * gn.cwiseAbs().maxCoeff());
  // ≥ 2R: the input term alone contributes 2R on the diagonal blocks.
  const double r = setup.problem.input_weight()(0, 0);
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<MatrixXd>(gn).eigenvalues().minCoeff(), 2 * r * (1 - 1e-12));
}

}  // namespace
}  // namespace gpmpc

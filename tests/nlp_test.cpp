// The NMPC program (22): exact first derivatives (AD + forward sensitivities) against central
// finite differences, for Taylor and exact moments, on stages that take each AD scalar (Jet,
// WideJet, AutoDiff).
#include "gpmpc/mpc/nlp.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <memory>
#include <ostream>
#include <random>
#include <string>

#include "support/mpc_setups.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

// ∇cost and ∂g/∂U of evaluate() at u against central differences of its values.
void expect_derivatives_match_central_differences(GpMpcNlp& nlp, const VectorXd& u) {
  double cost = 0;
  VectorXd grad, g;
  MatrixXd jac;
  ASSERT_EQ(nlp.evaluate(u, cost, &grad, &g, &jac), PropagationStatus::success);
  ASSERT_EQ(g.size(), nlp.num_constraints());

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
  // ∂g/∂U is block lower triangular, exactly: the Ipopt program declares only the entries of
  // the rows of stage block i (state rows of stage i+1, input rows of stage i) in the columns
  // of μu(0..i).
  const Index nu = nlp.problem().system().input_dim();
  const Index rows_per_stage = nlp.num_constraints() / nlp.problem().horizon();
  for (Index r = 0; r < g.size(); ++r)
    for (Index k = (r / rows_per_stage + 1) * nu; k < u.size(); ++k)
      EXPECT_EQ(jac(r, k), 0.0) << "constraint row " << r << ", variable " << k;
  // The value of evaluate() is the propagated cost.
  double again = 0;
  nlp.evaluate(u, again);
  EXPECT_EQ(again, cost);
}

class NlpDerivatives : public ::testing::TestWithParam<MomentMethod> {};

TEST_P(NlpDerivatives, GradientAndJacobianMatchCentralDifferences) {
  const Index np = 6;
  VanDerPolSetup setup(11, np);
  GpMpcNlp nlp(setup.problem, GetParam());
  ASSERT_EQ(nlp.stage_variables(), 2 + 3 + 1);
  ASSERT_EQ(nlp.covariance_derivatives(), GetParam() == MomentMethod::exact
                                              ? CovarianceDerivatives::jet
                                              : CovarianceDerivatives::closed_form);
  MatrixXd reference(2, np);
  for (Index i = 0; i < np; ++i) reference.col(i) << std::sin(0.4 * double(i)), 0.3;
  nlp.set_data((VectorXd(2) << 0.5, -0.3).finished(), reference);
  ASSERT_EQ(nlp.num_constraints(), np * (2 + 2));
  std::mt19937_64 rng(3);
  expect_derivatives_match_central_differences(nlp, random_vector(rng, np, 1.0));
}

INSTANTIATE_TEST_SUITE_P(Methods, NlpDerivatives,
                         ::testing::Values(MomentMethod::taylor, MomentMethod::exact,
                                           MomentMethod::mean_equivalent));

/// A random nonlinear system with nx states and nu = 2 inputs, wide enough that a stage has
/// more than kMaxJetVariables AD variables: x+ = x + Ts (A x + B u + quadratic and cubic
/// couplings), so that the nominal Jacobian's own derivatives (the chain rule through Jet2 in
/// NominalLinearizationTpl) matter; a 2-output GP on (x0, x2, u0) enters two states; random
/// feedback K; two state rows and an input box with chance levels; GP noise included.
struct WideSetup {
  static constexpr Index nu = 2;
  Index nx;
  std::shared_ptr<const GpModel> gp;
  GpSystem system;
  MpcProblem problem;

  WideSetup(Index states, std::uint64_t seed, Index horizon)
      : nx(states),
        gp(make_gp(seed)),
        system(make_system(states, gp, seed)),
        problem(system, horizon) {
    problem.set_weights(MatrixXd::Identity(nx, nx) * 5.0, MatrixXd::Identity(nu, nu) * 0.1);
    MatrixXd sx = MatrixXd::Zero(2, nx);
    sx(0, 0) = 1;
    sx(0, 1) = 0.4;
    sx(1, nx - 1) = -1;
    problem.set_state_constraints({sx, VectorXd::Constant(2, 3.0)}, 0.9);
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(nu, -4), VectorXd::Constant(nu, 4)), 0.95);
  }
  static std::shared_ptr<const GpModel> make_gp(std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    return std::make_shared<const GpModel>(random_gp_model(rng, 3, {12, 7}));
  }
  static GpSystem make_system(Index nx, const std::shared_ptr<const GpModel>& gp,
                              std::uint64_t seed) {
    std::mt19937_64 rng(seed + 1);
    const MatrixXd a = 0.3 * random_normal_matrix(rng, nx, nx);
    const MatrixXd b = random_normal_matrix(rng, nx, nu);
    NominalDynamics f(nx, nu, [a, b, nx](const auto& x, const auto& u, auto& xn) {
      const double ts = 0.1;
      for (Index r = 0; r < nx; ++r) {
        auto v = x[r];  // copies the scalar type of f's instantiation
        v = 0.2 * x[r] * x[(r + 1) % nx] - 0.05 * x[r] * x[r] * x[r] + 0.3 * x[r] * u[r % nu];
        for (Index c = 0; c < nx; ++c) v += a(r, c) * x[c];
        for (Index c = 0; c < nu; ++c) v += b(r, c) * u[c];
        xn[r] = x[r] + ts * v;
      }
    });
    MatrixXd s = MatrixXd::Zero(3, nx + nu);  // the GP sees (x0, x2, u0)
    s(0, 0) = 1;
    s(1, 2) = 1;
    s(2, nx) = 1;
    MatrixXd bd = MatrixXd::Zero(nx, 2);
    bd(1, 0) = 0.1;
    bd(nx - 1, 1) = 0.08;
    bd(3, 1) = 0.05;
    GpSystem sys(std::move(f), gp, bd, s);
    sys.set_feedback_gain(0.2 * random_normal_matrix(rng, nu, nx)).set_gp_noise(Noise::include);
    return sys;
  }
};

struct WideCase {
  Index nx;
  MomentMethod method;
};

void PrintTo(const WideCase& c, std::ostream* os) {
  *os << "nx = " << c.nx << ", " << (c.method == MomentMethod::taylor ? "Taylor" : "exact");
}

class NlpWideStageDerivatives : public ::testing::TestWithParam<WideCase> {};

// nx = 8: 8 + 36 + 2 = 46 variables, vech Σx in WideJet for exact moments (as the QArm's
// 8 + 36 + 4); nx = 11: 11 + 66 + 2 = 79, vech Σx in AutoDiff. Taylor: vech Σx in closed form.
TEST_P(NlpWideStageDerivatives, GradientAndJacobianMatchCentralDifferences) {
  const Index nx = GetParam().nx, np = 4;
  WideSetup setup(nx, 21, np);
  GpMpcNlp nlp(setup.problem, GetParam().method);
  ASSERT_GT(nlp.stage_variables(), kMaxJetVariables);
  const CovarianceDerivatives expected = GetParam().method != MomentMethod::exact
                                             ? CovarianceDerivatives::closed_form
                                         : nx == 8 ? CovarianceDerivatives::wide_jet
                                                   : CovarianceDerivatives::autodiff;
  ASSERT_EQ(nlp.covariance_derivatives(), expected);
  std::mt19937_64 rng(8);
  MatrixXd reference(nx, np);
  for (Index i = 0; i < np; ++i) reference.col(i) = random_vector(rng, nx, 1.0);
  nlp.set_data(random_vector(rng, nx, 0.8), reference);
  expect_derivatives_match_central_differences(nlp, random_vector(rng, np * WideSetup::nu, 1.0));
  // The trajectory is stochastic (the tightened rows and trace terms have derivatives in Σx).
  EXPECT_GT(nlp.trajectory().state_cov.back().trace(), 1e-4);
}

INSTANTIATE_TEST_SUITE_P(Stages, NlpWideStageDerivatives,
                         ::testing::Values(WideCase{8, MomentMethod::taylor},
                                           WideCase{8, MomentMethod::exact},
                                           WideCase{11, MomentMethod::taylor},
                                           WideCase{11, MomentMethod::exact}),
                         [](const ::testing::TestParamInfo<WideCase>& info) {
                           return "nx" + std::to_string(info.param.nx) + "_" +
                                  (info.param.method == MomentMethod::taylor ? "taylor" : "exact");
                         });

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
  EXPECT_GE(Eigen::SelfAdjointEigenSolver<MatrixXd>(gn).eigenvalues().minCoeff(),
            2 * r * (1 - 1e-12));
}

}  // namespace
}  // namespace gpmpc

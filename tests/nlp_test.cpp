// The NMPC program (22): exact first derivatives (AD + forward sensitivities) against central
// finite differences, for Taylor and exact moments.
#include <gtest/gtest.h>

#include <random>

#include "gpmpc/mpc/nlp.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

struct VanDerPolSetup {
  std::shared_ptr<const GpModel> gp;
  GpSystem system;
  MpcProblem problem;

  explicit VanDerPolSetup(std::uint64_t seed, Index horizon)
      : gp(make_gp(seed)), system(make_system(gp)), problem(system, horizon) {
    problem.set_weights(MatrixXd::Identity(2, 2) * 10.0, MatrixXd::Identity(1, 1) * 0.1);
    MatrixXd sx(2, 2);
    sx << 1, 0, 0.3, 1;
    problem.set_state_constraints({sx, VectorXd::Constant(2, 2.0)}, 0.9);
    problem.set_input_constraints(Polytope::box(VectorXd::Constant(1, -3), VectorXd::Constant(1, 3)),
                                  0.95);
  }
  static std::shared_ptr<const GpModel> make_gp(std::uint64_t seed) {
    std::mt19937_64 rng(seed);
    return std::make_shared<const GpModel>(random_gp_model(rng, 2, {15, 8}));
  }
  static GpSystem make_system(const std::shared_ptr<const GpModel>& gp) {
    NominalDynamics vdp(2, 1, [](const auto& x, const auto& u, auto& xn) {
      const double ts = 0.05;
      xn[0] = x[0] + ts * x[1];
      xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
    });
    MatrixXd s = MatrixXd::Zero(2, 3);  // the GP sees (x2, u)
    s(0, 1) = 1;
    s(1, 2) = 1;
    GpSystem sys(vdp, gp, (MatrixXd(2, 2) << 0.0, 0.02, 0.05, 0.03).finished(), s);
    sys.set_feedback_gain((MatrixXd(1, 2) << 0.4, 0.7).finished()).set_gp_noise(Noise::include);
    return sys;
  }
};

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

}  // namespace
}  // namespace gpmpc

// The Ipopt NMPC reference (22): the LQ solution, KKT conditions with active bounds, the GP
// problem, warm start and its initial barrier, and safe fallbacks on failure or bad input.
#include "gpmpc/mpc/nmpc.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <limits>
#include <stdexcept>

#include "gpmpc/mpc/nlp.hpp"
#include "support/mpc_setups.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

NmpcSettings tight() {
  NmpcSettings s;
  s.tolerance = 1e-10;
  s.max_iterations = 500;
  return s;
}

TEST(Nmpc, LinearSystemWithoutGpGivesTheLqSolution) {
  LinearCase c;
  MatrixXd h;
  VectorXd lin;
  c.condensed(h, lin);
  const VectorXd lq = h.llt().solve(lin);
  NmpcController nmpc(c.problem, tight());
  const NmpcResult result = nmpc.step(c.x0, c.reference);
  ASSERT_EQ(result.status, NmpcStatus::success) << result.solver_message;
  const VectorXd u = Eigen::Map<const VectorXd>(result.plan.data(), result.plan.size());
  EXPECT_LT((u - lq).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_DOUBLE_EQ(result.input[0], result.plan(0, 0));
  EXPECT_GT(result.iterations, 0);
}

TEST(Nmpc, GaussNewtonSolvesTheLinearProblemInAFewIterations) {
  // The Gauss–Newton Hessian is exact here (nlp_test): Ipopt's Newton steps on a QP.
  LinearCase c;
  NmpcSettings settings = tight();
  settings.hessian = NmpcHessian::gauss_newton;
  NmpcController nmpc(c.problem, settings);
  const NmpcResult result = nmpc.step(c.x0, c.reference);
  ASSERT_EQ(result.status, NmpcStatus::success) << result.solver_message;
  const VectorXd u = Eigen::Map<const VectorXd>(result.plan.data(), result.plan.size());
  EXPECT_LT((u - c.lq_solution()).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LE(result.iterations, 3);
}

TEST(Nmpc, ActiveInputBoundsSatisfyTheKktConditions) {
  LinearCase c;
  const double bound = 0.6;
  c.problem.set_input_constraints(
      Polytope::box(VectorXd::Constant(1, -bound), VectorXd::Constant(1, bound)), 0.95);
  MatrixXd h;
  VectorXd lin;
  c.condensed(h, lin);
  NmpcController nmpc(c.problem, tight());
  const NmpcResult result = nmpc.step(c.x0, c.reference);
  ASSERT_EQ(result.status, NmpcStatus::success) << result.solver_message;
  const VectorXd u = Eigen::Map<const VectorXd>(result.plan.data(), result.plan.size());
  const VectorXd grad = h * u - lin;  // ∇J of the condensed QP
  Index active = 0;
  for (Index k = 0; k < u.size(); ++k) {
    EXPECT_LE(std::abs(u[k]), bound + 1e-8);
    if (u[k] > bound - 1e-6) {  // upper bound active: multiplier −∇J ≥ 0
      EXPECT_LE(grad[k], 1e-6);
      ++active;
    } else if (u[k] < -bound + 1e-6) {
      EXPECT_GE(grad[k], -1e-6);
      ++active;
    } else {
      EXPECT_NEAR(grad[k], 0.0, 1e-6) << "inactive input " << k;
    }
  }
  EXPECT_GT(active, 0) << "the test needs active bounds";
}

TEST(Nmpc, GpProblemConvergesToAFeasibleBetterPlanAndWarmStarts) {
  for (MomentMethod method : {MomentMethod::taylor, MomentMethod::exact}) {
    VanDerPolSetup setup(11, 10);
    NmpcSettings settings;
    settings.method = method;
    NmpcController nmpc(setup.problem, settings);
    const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
    MatrixXd reference(2, 10);
    for (Index i = 0; i < 10; ++i) reference.col(i) << 1.0, 0.0;
    const NmpcResult first = nmpc.step(x0, reference);
    ASSERT_EQ(first.status, NmpcStatus::success) << first.solver_message;

    GpMpcNlp nlp(setup.problem, method);
    nlp.set_data(x0, reference);
    double cost = 0, zero_cost = 0;
    VectorXd g;
    const VectorXd u = Eigen::Map<const VectorXd>(first.plan.data(), first.plan.size());
    ASSERT_EQ(nlp.evaluate(u, cost, nullptr, &g), PropagationStatus::success);
    EXPECT_NEAR(cost, first.cost, 1e-9 * std::abs(cost));
    EXPECT_LE((g - nlp.constraint_upper_bounds()).maxCoeff(), 1e-6);
    nlp.evaluate(VectorXd::Zero(u.size()), zero_cost);
    EXPECT_LT(cost, zero_cost);

    // Restarting from the solution converges at once.
    nmpc.set_initial_plan(first.plan);
    const NmpcResult again = nmpc.step(x0, reference);
    ASSERT_EQ(again.status, NmpcStatus::success);
    EXPECT_LE(again.iterations, first.iterations);
    EXPECT_LT((again.plan - first.plan).cwiseAbs().maxCoeff(), 1e-4);
  }
}

// With the Gauss–Newton Hessian Ipopt's barrier is monotone from NmpcSettings::initial_barrier:
// restarted from its own solution, the default small barrier stays near it and converges in
// fewer iterations than Ipopt's own default 0.1, which first moves the iterate away from the
// constraints. (With the limited-memory Hessian Ipopt adapts the barrier itself.)
TEST(Nmpc, SmallInitialBarrierKeepsAWarmStartNearTheSolution) {
  VanDerPolSetup setup(11, 10);
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  MatrixXd reference(2, 10);
  for (Index i = 0; i < 10; ++i) reference.col(i) << 1.0, 0.0;
  auto restart_iterations = [&](double initial_barrier) {
    NmpcSettings s;
    s.method = MomentMethod::taylor;
    s.hessian = NmpcHessian::gauss_newton;
    s.initial_barrier = initial_barrier;
    s.tolerance = 1e-6;  // the QArm example's
    NmpcController nmpc(setup.problem, s);
    const NmpcResult first = nmpc.step(x0, reference);
    EXPECT_EQ(first.status, NmpcStatus::success) << first.solver_message;
    nmpc.set_initial_plan(first.plan);
    const NmpcResult again = nmpc.step(x0, reference);
    EXPECT_EQ(again.status, NmpcStatus::success) << again.solver_message;
    EXPECT_LT((again.plan - first.plan).cwiseAbs().maxCoeff(), 1e-4);
    return again.iterations;
  };
  EXPECT_LT(restart_iterations(NmpcSettings{}.initial_barrier), restart_iterations(0.1));
  for (double bad : {0.0, -1e-3, std::numeric_limits<double>::quiet_NaN()}) {
    NmpcSettings s;
    s.initial_barrier = bad;
    EXPECT_THROW(NmpcController(setup.problem, s), std::invalid_argument) << bad;
  }
}

TEST(Nmpc, FailuresApplyTheShiftedPlanClippedToTheBox) {
  VanDerPolSetup setup(11, 10);
  NmpcSettings settings;
  settings.method = MomentMethod::exact;
  NmpcController nmpc(setup.problem, settings);
  MatrixXd reference = MatrixXd::Zero(2, 10);
  MatrixXd plan(1, 10);
  for (Index i = 0; i < 10; ++i) plan(0, i) = 1.0 * double(i);  // beyond the box |u| ≤ 3
  nmpc.set_initial_plan(plan);

  // NaN in the state: invalid input, the plan clipped to [−3, 3].
  VectorXd bad = VectorXd::Zero(2);
  bad[0] = std::nan("");
  NmpcResult r = nmpc.step(bad, reference);
  EXPECT_EQ(r.status, NmpcStatus::invalid_input);
  EXPECT_TRUE(r.used_fallback);
  EXPECT_EQ(r.input[0], 0.0);
  EXPECT_EQ(r.plan.maxCoeff(), 3.0);

  // The next step shifts the plan by one: its first input is the old second one, 1.0.
  MatrixXd bad_reference = reference;
  bad_reference(1, 4) = std::numeric_limits<double>::infinity();
  r = nmpc.step(VectorXd::Zero(2), bad_reference);
  EXPECT_EQ(r.status, NmpcStatus::invalid_input);
  EXPECT_EQ(r.input[0], 1.0);

  // An iteration limit: the solver stops early, the applied input is the shifted plan.
  NmpcSettings one;
  one.method = MomentMethod::exact;
  one.max_iterations = 1;
  NmpcController limited(setup.problem, one);
  limited.set_initial_plan(plan);
  r = limited.step((VectorXd(2) << 0.5, -0.3).finished(), reference);
  EXPECT_EQ(r.status, NmpcStatus::max_iterations) << r.solver_message;
  EXPECT_TRUE(r.used_fallback);
  EXPECT_TRUE(r.input.allFinite());
  EXPECT_EQ(r.input[0], 0.0);
  EXPECT_LE(r.plan.cwiseAbs().maxCoeff(), 3.0);
}

}  // namespace
}  // namespace gpmpc

// Iterated LPV-MPC (Algorithm 1) against the Ipopt reference (22): the same plan where both
// solve the same QP, and the cost gap to NL-EM on a GP model. Needs gpmpc::ipopt.
#include <gtest/gtest.h>

#include <iostream>
#include <memory>
#include <vector>

#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nlp.hpp"
#include "gpmpc/mpc/nmpc.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "support/mpc_setups.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

VectorXd flat(const MatrixXd& m) { return Eigen::Map<const VectorXd>(m.data(), m.size()); }

TEST(LpvMpc, ActiveInputBoundsMatchTheIpoptReference) {
  LinearCase c;
  c.problem.set_input_constraints(
      Polytope::box(VectorXd::Constant(1, -0.6), VectorXd::Constant(1, 0.6)), 0.95);
  LpvMpc lpv(c.problem);
  const LpvResult& r = lpv.step(c.x0, c.reference);
  ASSERT_EQ(r.status, LpvStatus::converged);
  NmpcSettings tight;
  tight.tolerance = 1e-10;
  NmpcController nmpc(c.problem, tight);
  const NmpcResult ref = nmpc.step(c.x0, c.reference);
  ASSERT_EQ(ref.status, NmpcStatus::success);
  EXPECT_LT((r.plan - ref.plan).cwiseAbs().maxCoeff(), 1e-6);
  EXPECT_LE(r.plan.cwiseAbs().maxCoeff(), 0.6 + 1e-12);
}

TEST(LpvMpc, CostGapToNlEmIsRecorded) {
  VanDerPolSetup setup(11, 10);
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  MatrixXd reference(2, 10);
  for (Index i = 0; i < 10; ++i) reference.col(i) << 1.0, 0.0;
  LpvSettings settings;
  settings.scheduling_tolerance = 1e-9;
  settings.max_iterations = 60;
  LpvMpc lpv(setup.problem, settings);
  const LpvResult& r = lpv.step(x0, reference);
  ASSERT_EQ(r.status, LpvStatus::converged);
  NmpcController nmpc(setup.problem);
  const NmpcResult nl = nmpc.step(x0, reference);
  ASSERT_EQ(nl.status, NmpcStatus::success);
  GpMpcNlp nlp(setup.problem, MomentMethod::exact);
  nlp.set_data(x0, reference);
  double lpv_cost = 0;
  ASSERT_EQ(nlp.evaluate(flat(r.plan), lpv_cost), PropagationStatus::success);
  const double gap = (lpv_cost - nl.cost) / nl.cost;
  RecordProperty("lpv_em_cost", std::to_string(lpv_cost));
  RecordProperty("nl_em_cost", std::to_string(nl.cost));
  RecordProperty("relative_gap", std::to_string(gap));
  std::cout << "cost (20): LPV-EM " << lpv_cost << ", NL-EM " << nl.cost << ", relative gap " << gap
            << "\n";
  // The LPV fixed point need not be a KKT point of (22), but it is a good plan: well below
  // the zero plan's cost.
  double zero_cost = 0;
  nlp.evaluate(VectorXd::Zero(10), zero_cost);
  EXPECT_LT(lpv_cost, zero_cost);
  EXPECT_TRUE(std::isfinite(gap));
}

// Soft state constraints the plan must violate (a box x0 lies far outside): both QP solvers'
// LPV-MPC and the Ipopt reference solve the same exact-penalty problem (a linear system
// without GP: one QP), with the same plan and the same largest slack.
TEST(LpvMpc, SoftStateConstraintsMatchTheIpoptReference) {
  LinearCase c;
  c.constrain_to_an_unreachable_state_box(SoftPenalty::uniform(4, 5.0, 2.0));
  NmpcSettings tight;
  tight.tolerance = 1e-10;
  NmpcController nmpc(c.problem, tight);
  const NmpcResult ref = nmpc.step(c.x0, c.reference);
  ASSERT_EQ(ref.status, NmpcStatus::success);
  ASSERT_GT(ref.max_slack, 0.1);
  std::vector<std::unique_ptr<qp::StageQpSolver>> solvers;
  solvers.push_back(std::make_unique<qp::CondensingSolver>());
  solvers.push_back(std::make_unique<qp::RiccatiSolver>());
  for (auto& solver : solvers) {
    LpvMpc lpv(c.problem, {}, std::move(solver));
    const LpvResult& r = lpv.step(c.x0, c.reference);
    ASSERT_EQ(r.status, LpvStatus::converged);
    EXPECT_LT((r.plan - ref.plan).cwiseAbs().maxCoeff(), 1e-6);
    EXPECT_NEAR(r.max_slack, ref.max_slack, 1e-6);
    EXPECT_LE(r.plan.cwiseAbs().maxCoeff(), 0.6 + 1e-12);  // inputs stay hard
  }
}

// An input box far narrower than the back-off Σx builds up over the horizon: LPV-MPC and NMPC
// both cap the tightening (the QP and the NLP stay feasible) and report the capped stages.
TEST(LpvMpc, BoxEmptyingTighteningIsCappedAndReportedByBothControllers) {
  VanDerPolSetup setup(11, 10);
  setup.problem.set_input_constraints(
      Polytope::box(VectorXd::Constant(1, -0.01), VectorXd::Constant(1, 0.01)), 0.9545);
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  MatrixXd reference = MatrixXd::Zero(2, 10);
  reference.row(0).setConstant(1.0);
  LpvMpc lpv(setup.problem);
  const LpvResult& r = lpv.step(x0, reference);
  EXPECT_NE(r.status, LpvStatus::qp_failed);
  EXPECT_EQ(r.qp_status, qp::Status::optimal);
  ASSERT_EQ(r.chance_level_capped.size(), 11u);
  EXPECT_FALSE(r.chance_level_capped[0]);  // Σx(0) = 0: nothing to back off
  const double capped_half_width = (1 - ChanceConstraint::kDefaultMaxBackoffFraction) * 0.01;
  int capped = 0;
  for (Index i = 0; i < 10; ++i) {
    if (!r.chance_level_capped[std::size_t(i)]) continue;
    ++capped;
    EXPECT_LE(std::abs(r.plan(0, i)), capped_half_width + 1e-9) << "stage " << i;
  }
  EXPECT_GT(capped, 0);
  // Uncapped, the back-off K Σx Kᵀ of the plan's prediction would empty the box somewhere.
  const MatrixXd& k = setup.system.feedback_gain();
  double widest_backoff = 0;
  for (Index i = 0; i < 10; ++i)
    widest_backoff = std::max(
        widest_backoff,
        setup.problem.input_constraints()->factor() *
            std::sqrt((k * lpv.prediction().state_cov[std::size_t(i)] * k.transpose())(0, 0)));
  EXPECT_GT(widest_backoff, 0.01);

  NmpcController nmpc(setup.problem);
  const NmpcResult n = nmpc.step(x0, reference);
  EXPECT_TRUE(n.status == NmpcStatus::success || n.status == NmpcStatus::acceptable)
      << to_string(n.status);
  EXPECT_FALSE(n.used_fallback);
  ASSERT_EQ(n.chance_level_capped.size(), 11u);
  int nmpc_capped = 0;
  for (Index i = 0; i < 10; ++i) {
    if (!n.chance_level_capped[std::size_t(i)]) continue;
    ++nmpc_capped;
    EXPECT_LE(std::abs(n.plan(0, i)), capped_half_width + 1e-6) << "stage " << i;
  }
  EXPECT_GT(nmpc_capped, 0);
}

}  // namespace
}  // namespace gpmpc

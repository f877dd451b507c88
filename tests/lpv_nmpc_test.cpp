// Iterated LPV-MPC (Algorithm 1) against the Ipopt reference (22): the same plan where both
// solve the same QP, and the cost gap to NL-EM on a GP model. Needs gpmpc::ipopt.
#include <gtest/gtest.h>

#include <iostream>

#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nlp.hpp"
#include "gpmpc/mpc/nmpc.hpp"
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

}  // namespace
}  // namespace gpmpc

// Iterated LPV-MPC (Algorithm 1): the LTI case, fixed points, acceleration and failures. Its
// comparisons with the Ipopt reference are in lpv_nmpc_test.cpp.
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <limits>
#include <stdexcept>

#include "gpmpc/mpc/lpv_mpc.hpp"
#include "gpmpc/mpc/nlp.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "support/allocation_counter.hpp"
#include "support/mpc_setups.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

constexpr double kInf = std::numeric_limits<double>::infinity();

VectorXd flat(const MatrixXd& m) { return Eigen::Map<const VectorXd>(m.data(), m.size()); }

TEST(LpvMpc, LinearModelFirstQpIsTheLtiMpcAndTheSecondConfirms) {
  LinearCase c;
  LpvSettings settings;
  settings.max_iterations = 10;
  LpvMpc lpv(c.problem, settings);
  const LpvResult& r = lpv.step(c.x0, c.reference);
  EXPECT_EQ(r.status, LpvStatus::converged);
  EXPECT_EQ(r.iterations, 2);  // the second QP is the first one again
  ASSERT_EQ(r.scheduling_difference.size(), 2u);
  EXPECT_GT(r.scheduling_difference[0], settings.scheduling_tolerance);
  EXPECT_LT(r.scheduling_difference[1], 1e-12);
  EXPECT_LT((flat(r.plan) - c.lq_solution()).cwiseAbs().maxCoeff(), 1e-9);
  // With nloop = 1 (Remark 2), also at the cold step, the single QP already gives the plan.
  settings.max_iterations = 1;
  settings.cold_start_iterations = 1;
  LpvMpc once(c.problem, settings);
  const LpvResult& r1 = once.step(c.x0, c.reference);
  EXPECT_EQ(r1.status, LpvStatus::not_converged);
  EXPECT_LT((flat(r1.plan) - c.lq_solution()).cwiseAbs().maxCoeff(), 1e-9);
}

// The real-time iteration's cold step (no plan to shift: the first step, or after reset())
// iterates as a step of cold_start_iterations QPs does, bit for bit; a step from the shifted
// plan runs one QP.
TEST(LpvMpc, RealTimeIterationIteratesItsColdStepAndRunsOneQpFromAShiftedPlan) {
  VanDerPolSetup vdp(11, 10);
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  MatrixXd reference = MatrixXd::Zero(2, 10);
  for (Index i = 0; i < 10; ++i) reference(0, i) = 0.4 * std::sin(0.5 * double(i));
  LpvSettings full;
  full.max_iterations = 10;
  LpvSettings rti = full;
  rti.max_iterations = 1;
  rti.cold_start_iterations = full.max_iterations;
  LpvMpc iterated(vdp.problem, full), real_time(vdp.problem, rti);
  const LpvResult cold = iterated.step(x0, reference);
  ASSERT_GT(cold.iterations, 1);          // else the test shows nothing
  for (int pass = 0; pass < 2; ++pass) {  // the first step, then again after reset()
    const LpvResult& first = real_time.step(x0, reference);
    EXPECT_EQ(first.iterations, cold.iterations) << "pass " << pass;
    EXPECT_EQ(first.status, cold.status) << "pass " << pass;
    EXPECT_EQ(first.plan, cold.plan) << "pass " << pass;
    EXPECT_EQ(real_time.step(x0, reference).iterations, 1) << "pass " << pass;
    real_time.reset();
  }
  // cold_start_iterations = 1: the cold step runs one QP too.
  rti.cold_start_iterations = 1;
  LpvMpc single(vdp.problem, rti);
  EXPECT_EQ(single.step(x0, reference).iterations, 1);
  rti.cold_start_iterations = -1;
  EXPECT_THROW(LpvMpc(vdp.problem, rti), std::invalid_argument);
}

// A real-time iteration's step from the shifted plan applies the QP's plan unsimulated: its
// prediction is the simulation (12) of the shifted plan at the measured state, which the QP was
// built on, checked against a Propagator of its own.
TEST(LpvMpc, RealTimeIterationAppliesTheQpPlanAndPredictsTheShiftedPlan) {
  VanDerPolSetup vdp(11, 10);
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  const VectorXd x1 = (VectorXd(2) << 0.45, -0.2).finished();
  MatrixXd reference = MatrixXd::Zero(2, 10);
  for (Index i = 0; i < 10; ++i) reference(0, i) = 0.4 * std::sin(0.5 * double(i));
  LpvSettings rti;
  rti.max_iterations = 1;
  LpvMpc lpv(vdp.problem, rti);
  const MatrixXd cold_plan = lpv.step(x0, reference).plan;
  const LpvResult& r = lpv.step(x1, reference);
  ASSERT_EQ(r.iterations, 1);
  const VectorXd& qp_u = lpv.solver().solution().u;
  EXPECT_EQ(flat(r.plan), qp_u);
  EXPECT_TRUE(r.scheduling_difference.empty());
  ASSERT_EQ(r.step_length.size(), 1u);
  EXPECT_EQ(r.step_length[0], 1.0);

  MatrixXd shifted(cold_plan.rows(), cold_plan.cols());
  shifted.leftCols(9) = cold_plan.rightCols(9);
  shifted.col(9) = cold_plan.col(9);
  Propagator propagator(vdp.system, 10);
  Trajectory expected = propagator.make_trajectory();
  ASSERT_EQ(propagator.propagate(rti.method, x1, shifted, expected), PropagationStatus::success);
  const Trajectory& predicted = lpv.prediction();
  for (std::size_t i = 0; i <= 10; ++i) {
    EXPECT_LT((predicted.state_mean[i] - expected.state_mean[i]).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LT((predicted.state_cov[i] - expected.state_cov[i]).cwiseAbs().maxCoeff(), 1e-12);
  }
  EXPECT_GT((r.plan - shifted).cwiseAbs().maxCoeff(), 1e-6);  // else the test shows nothing
}

// The time budget, on a clock injected by the test that advances 1 ms at every reading, so that
// durations count the step's timer readings: deterministic, independent of the machine.
TEST(LpvMpc, TimeBudgetStopsTheIterationAndAppliesTheBestPlanSoFar) {
  VanDerPolSetup vdp(11, 10);
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  MatrixXd reference = MatrixXd::Zero(2, 10);
  for (Index i = 0; i < 10; ++i) reference(0, i) = 0.4 * std::sin(0.5 * double(i));
  double ticks = 0;
  LpvSettings settings;
  settings.scheduling_tolerance = 1e-300;  // never converges: every step runs to its limit
  settings.cold_start_iterations = 0;      // every step is cold: its limit is max_iterations
  settings.clock = [&ticks] { return ticks += 1e-3; };
  auto run = [&](int max_iterations, double budget) {
    LpvSettings s = settings;
    s.max_iterations = max_iterations;
    s.time_budget_s = budget;
    LpvMpc lpv(vdp.problem, s);
    return lpv.step(x0, reference);
  };
  // One iteration's duration on this clock: the difference of one- and two-QP steps.
  const LpvResult one = run(1, kInf), two = run(2, kInf);
  ASSERT_EQ(one.status, LpvStatus::not_converged);
  ASSERT_EQ(two.iterations, 2);
  const double iteration = two.total_time_s - one.total_time_s;
  ASSERT_GT(iteration, 0.0);
  const LpvResult unlimited = run(10, kInf);
  ASSERT_EQ(unlimited.iterations, 10);
  const double budget = one.total_time_s + 2.5 * iteration;  // room for about three QPs
  const LpvResult r = run(10, budget);
  EXPECT_EQ(r.status, LpvStatus::deadline);
  EXPECT_GE(r.iterations, 2);
  EXPECT_LT(r.iterations, unlimited.iterations);
  EXPECT_LE(r.total_time_s, budget + iteration + 1e-12);
  // The applied plan is the one a step limited to as many QPs applies (the best by merit).
  const LpvResult same = run(r.iterations, kInf);
  EXPECT_EQ(r.plan, same.plan);
  EXPECT_EQ(r.merit, same.merit);
  EXPECT_TRUE(r.input.allFinite());
  EXPECT_LE(r.input.cwiseAbs().maxCoeff(), 3.0);
  // The first QP always runs, however small the budget.
  const LpvResult tiny = run(10, 1e-9);
  EXPECT_EQ(tiny.status, LpvStatus::deadline);
  EXPECT_EQ(tiny.iterations, 1);
  EXPECT_EQ(tiny.plan, one.plan);
  LpvSettings bad;
  bad.time_budget_s = 0;
  EXPECT_THROW(LpvMpc(vdp.problem, bad), std::invalid_argument);
}

// The default QP solver follows the dynamics: Riccati where A(p) changes with the
// scheduling, condensing where only vectors do; both give the same plan.
TEST(LpvMpc, DefaultQpSolverIsRiccatiExactlyWhenTheDynamicsChangeWithTheScheduling) {
  auto is_riccati = [](const LpvMpc& lpv) {
    return dynamic_cast<const qp::RiccatiSolver*>(&lpv.solver()) != nullptr;
  };
  LinearCase linear;
  LpvSettings plain;  // the paper's (14): A = ∂f/∂w, constant for a linear f
  EXPECT_FALSE(scheduling_changes_dynamics(linear.problem, plain));
  EXPECT_FALSE(is_riccati(LpvMpc(linear.problem, plain)));

  VanDerPolSetup vdp(11, 10);  // f nonlinear (Van der Pol Euler step)
  EXPECT_TRUE(scheduling_changes_dynamics(vdp.problem, plain));
  LpvMpc automatic(vdp.problem, plain);
  EXPECT_TRUE(is_riccati(automatic));
  LpvMpc dense(vdp.problem, plain, std::make_unique<qp::CondensingSolver>());  // overridden
  EXPECT_FALSE(is_riccati(dense));
  const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
  MatrixXd reference = MatrixXd::Zero(2, 10);
  for (Index i = 0; i < 10; ++i) reference(0, i) = 0.4 * std::sin(0.5 * double(i));
  const LpvResult& a = automatic.step(x0, reference);
  const LpvResult& b = dense.step(x0, reference);
  ASSERT_EQ(a.status, LpvStatus::converged);
  ASSERT_EQ(b.status, LpvStatus::converged);
  EXPECT_LT((a.plan - b.plan).cwiseAbs().maxCoeff(), 1e-8);

  LpvSettings taylor;
  taylor.method = MomentMethod::taylor;  // the GP gradient enters A, but there is no GP here
  EXPECT_FALSE(scheduling_changes_dynamics(linear.problem, taylor));
}

// The converged plan is a fixed point: the QP built at its own simulation gives it back.
TEST(LpvMpc, ConvergedPlanIsAFixedPointOnANonlinearGpModel) {
  for (MomentMethod method : {MomentMethod::exact, MomentMethod::taylor}) {
    VanDerPolSetup setup(11, 10);
    LpvSettings settings;
    settings.method = method;
    settings.scheduling_tolerance = 1e-10;
    // LPV-EM contracts by ~0.1 per iteration here, LPV-Taylor (whose A carries the GP
    // Jacobian) by only ~0.85: give it room to reach 1e-10.
    settings.max_iterations = 300;
    LpvMpc lpv(setup.problem, settings);
    const VectorXd x0 = (VectorXd(2) << 0.5, -0.3).finished();
    MatrixXd reference(2, 10);
    for (Index i = 0; i < 10; ++i) reference.col(i) << 1.0, 0.0;
    const LpvResult& r = lpv.step(x0, reference);
    ASSERT_EQ(r.status, LpvStatus::converged)
        << "method " << int(method) << ", last difference " << r.scheduling_difference.back()
        << " after " << r.iterations << " (step lengths "
        << Eigen::Map<const VectorXd>(r.step_length.data(), Index(r.step_length.size())).transpose()
        << "; differences "
        << Eigen::Map<const VectorXd>(r.scheduling_difference.data(),
                                      Index(r.scheduling_difference.size()))
               .transpose()
        << ")";
    const MatrixXd plan = r.plan;

    settings.max_iterations = 1;
    LpvMpc once(setup.problem, settings);
    once.set_plan(plan);
    const LpvResult& again = once.step(x0, reference);
    ASSERT_EQ(again.qp_status, qp::Status::optimal);
    EXPECT_LT((again.plan - plan).cwiseAbs().maxCoeff(), 1e-8);
    EXPECT_LT(again.scheduling_difference[0], 1e-8);
  }
}

// The merit of the applied plan is MpcProblem::cost (20) of its prediction (trace terms
// included, the problem's default) plus ρ times the summed violations of the tightened rows.
TEST(LpvMpc, MeritIsTheCostOfThePredictionPlusThePenaltyOfItsViolations) {
  VanDerPolSetup setup(13, 10);
  LpvSettings settings;
  settings.constraint_penalty = 50.0;
  LpvMpc lpv(setup.problem, settings);
  const VectorXd x0 = (VectorXd(2) << 1.2, 0.9).finished();
  MatrixXd reference(2, 10);
  for (Index i = 0; i < 10; ++i) reference.col(i) << 2.5, 0.0;  // pushes against x1 + ... ≤ 2
  const LpvResult& r = lpv.step(x0, reference);
  ASSERT_TRUE(r.status == LpvStatus::converged || r.status == LpvStatus::not_converged);
  const Trajectory& t = lpv.prediction();
  const MatrixXd& k = setup.system.feedback_gain();
  double violation = 0;
  const ChanceConstraint& st = *setup.problem.state_constraints();
  const ChanceConstraint& in = *setup.problem.input_constraints();
  for (Index i = 1; i <= 10; ++i)
    for (Index j = 0; j < st.rows(); ++j)
      violation += std::max(0.0, st.polytope().normals.row(j).dot(t.state_mean[std::size_t(i)]) -
                                     st.tightened_bound(j, t.state_cov[std::size_t(i)]));
  for (Index i = 0; i < 10; ++i) {
    const MatrixXd input_cov = k * t.state_cov[std::size_t(i)] * k.transpose();
    for (Index j = 0; j < in.rows(); ++j)
      violation += std::max(0.0, in.polytope().normals.row(j).dot(t.input_mean[std::size_t(i)]) -
                                     in.tightened_bound(j, input_cov));
  }
  const double expected = setup.problem.cost(t, reference) + 50.0 * violation;
  EXPECT_NEAR(r.merit, expected, 1e-10 * std::max(1.0, expected));
  EXPECT_EQ(r.step_length.size(), std::size_t(r.iterations));
}

TEST(LpvMpc, AccelerationDoesNotChangeTheConvergedPlan) {
  VanDerPolSetup setup(12, 10);
  const VectorXd x0 = (VectorXd(2) << -0.4, 0.6).finished();
  MatrixXd reference(2, 10);
  for (Index i = 0; i < 10; ++i) reference.col(i) << 0.8 * std::cos(0.2 * double(i)), 0.0;
  LpvSettings plain;
  plain.scheduling_tolerance = 1e-9;
  plain.max_iterations = 60;
  LpvSettings accelerated = plain;
  accelerated.acceleration_iterations = 5;
  accelerated.acceleration_tolerance = 1e-3;
  LpvMpc a(setup.problem, plain), b(setup.problem, accelerated);
  const LpvResult ra = a.step(x0, reference);
  const LpvResult rb = b.step(x0, reference);
  ASSERT_EQ(ra.status, LpvStatus::converged);
  ASSERT_EQ(rb.status, LpvStatus::converged);
  // Both stop within εp of the same fixed point; the plans agree to that order.
  EXPECT_LT((ra.plan - rb.plan).cwiseAbs().maxCoeff(), 1e-6);
}

// Linear f with a GP: A and B stay constant (LPV-EM), so after the first step every step only
// re-condenses vectors and must not allocate.
TEST(LpvMpc, StepDoesNotAllocateWhenOnlyVectorsChange) {
  std::mt19937_64 rng(4);
  const MatrixXd a = (MatrixXd(2, 2) << 1.0, 0.1, 0.0, 1.0).finished();
  const MatrixXd b = (MatrixXd(2, 1) << 0.005, 0.1).finished();
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 2, {25}));
  MatrixXd s = MatrixXd::Zero(2, 3);
  s(0, 1) = 1;
  s(1, 2) = 1;
  GpSystem system(linear_dynamics(a, b), gp, (MatrixXd(2, 1) << 0.0, 0.1).finished(), s);
  system.set_feedback_gain((MatrixXd(1, 2) << 0.5, 0.8).finished());
  MpcProblem problem(system, 20);
  problem.set_weights(MatrixXd::Identity(2, 2) * 10, MatrixXd::Identity(1, 1) * 0.1);
  problem.set_input_constraints(Polytope::box(VectorXd::Constant(1, -1), VectorXd::Constant(1, 1)),
                                0.95);
  // Hard, then soft state constraints: a box the reference leaves, with a penalty light
  // enough that the plan follows the reference out of it (the slacks bind).
  for (const bool soft : {false, true}) {
    if (soft)
      problem.set_state_constraints(
          Polytope::box(VectorXd::Constant(2, -0.3), VectorXd::Constant(2, 0.3)), 0.9,
          SoftPenalty::uniform(4, 0.01, 0.1));
    else
      problem.set_state_constraints(
          Polytope::box(VectorXd::Constant(2, -3), VectorXd::Constant(2, 3)), 0.9);
    LpvMpc lpv(problem);
    MatrixXd reference = MatrixXd::Zero(2, 20);
    reference.row(0).setConstant(0.5);
    VectorXd x = (VectorXd(2) << -0.2, 0.1).finished();
    lpv.step(x, reference);  // first step: the QP solver's setup allocates
    for (int k = 0; k < 3; ++k) {
      x[0] += 0.05;
      LpvStatus status = LpvStatus::invalid_input;
      const long n = allocations_during([&] { status = lpv.step(x, reference).status; });
      EXPECT_EQ(status, LpvStatus::converged) << "soft " << soft;
      EXPECT_EQ(n, 0) << "step " << k << " soft " << soft;
      if (soft) {
        EXPECT_GT(lpv.step(x, reference).max_slack, 1e-3);
      }
    }
  }
}

// The infeasible hard state box of the test below, soft: the step converges and reports how
// far the plan leaves the box.
TEST(LpvMpc, SoftStateConstraintsTurnAnInfeasibleQpIntoAConvergedStep) {
  LinearCase c;
  c.constrain_to_an_unreachable_state_box(SoftPenalty::uniform(4, 10.0, 1.0));
  for (const bool sparse : {false, true}) {
    LpvMpc lpv(c.problem, {},
               sparse ? std::unique_ptr<qp::StageQpSolver>(new qp::RiccatiSolver)
                      : std::unique_ptr<qp::StageQpSolver>(new qp::CondensingSolver));
    const LpvResult& r = lpv.step(c.x0, c.reference);
    EXPECT_EQ(r.status, LpvStatus::converged);
    EXPECT_EQ(r.qp_status, qp::Status::optimal);
    // x0 = (1, −0.5) lies 0.9 outside the box, and one step cannot close that.
    EXPECT_GT(r.max_slack, 0.1);
    EXPECT_LE(std::abs(r.input[0]), 0.6);
  }
}

TEST(LpvMpc, FailuresKeepTheInputFiniteAndInsideTheBox) {
  LinearCase c;
  c.constrain_to_an_unreachable_state_box();  // hard: the tightened QP is infeasible
  LpvMpc lpv(c.problem);
  const LpvResult& r = lpv.step(c.x0, c.reference);
  EXPECT_EQ(r.status, LpvStatus::qp_failed);
  EXPECT_EQ(r.qp_status, qp::Status::infeasible);
  EXPECT_TRUE(r.input.allFinite());
  EXPECT_LE(std::abs(r.input[0]), 0.6);

  LinearCase d;
  LpvMpc ok(d.problem);
  ok.step(d.x0, d.reference);
  VectorXd bad = d.x0;
  bad[1] = std::nan("");
  const LpvResult& rb = ok.step(bad, d.reference);
  EXPECT_EQ(rb.status, LpvStatus::invalid_input);
  EXPECT_TRUE(rb.input.allFinite());
  MatrixXd bad_ref = d.reference;
  bad_ref(0, 3) = std::nan("");
  EXPECT_EQ(ok.step(d.x0, bad_ref).status, LpvStatus::invalid_input);
  LpvSettings no_iterations;
  no_iterations.max_iterations = 0;
  EXPECT_THROW(LpvMpc(d.problem, no_iterations), std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc

// The parts of iterated LPV-MPC, each on its own: the scheduling, the QP builder (23)–(26),
// the merit, the input limits and the line search. LpvMpc, which composes them, is tested in
// lpv_test.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "gpmpc/mpc/lpv/input_limiter.hpp"
#include "gpmpc/mpc/lpv/line_search.hpp"
#include "gpmpc/mpc/lpv/merit.hpp"
#include "gpmpc/mpc/lpv/qp_builder.hpp"
#include "gpmpc/mpc/lpv/scheduling.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "support/mpc_setups.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

constexpr double kInf = std::numeric_limits<double>::infinity();

// A plan of Van der Pol inputs inside the box, and the reference it tracks.
MatrixXd vdp_plan(Index np) {
  MatrixXd plan(1, np);
  for (Index i = 0; i < np; ++i) plan(0, i) = 0.8 * std::cos(0.4 * double(i));
  return plan;
}
MatrixXd vdp_reference(Index np) {
  MatrixXd reference = MatrixXd::Zero(2, np);
  for (Index i = 0; i < np; ++i) reference(0, i) = 0.4 * std::sin(0.5 * double(i));
  return reference;
}
const VectorXd kVdpState = (VectorXd(2) << 0.5, -0.3).finished();

// A scheduling on the simulation of vdp_plan from kVdpState.
struct SimulatedScheduling {
  VanDerPolSetup vdp{11, 10};
  Propagator propagator{vdp.system, 10};
  Trajectory simulation = propagator.make_trajectory();
  Scheduling p = make_scheduling(propagator);
  explicit SimulatedScheduling(MomentMethod method) {
    EXPECT_EQ(propagator.propagate(method, kVdpState, vdp_plan(10), simulation),
              PropagationStatus::success);
    Scheduler(propagator, method).on_simulation(simulation, p);
  }
};

TEST(Scheduling, ChangeIsTheLargestDifferenceOverStagesBeforeTheLast) {
  SimulatedScheduling s(MomentMethod::exact);
  Scheduling q = make_scheduling(s.propagator);
  q.assign_point(s.p);
  EXPECT_EQ(scheduling_change(s.p, q), 0.0);
  EXPECT_EQ(scheduling_change(s.p, s.simulation), 0.0);
  q.state_mean[3][1] += 0.25;
  q.input_mean[7][0] -= 0.5;
  q.state_cov[2](0, 1) += 0.125;
  EXPECT_EQ(scheduling_change(s.p, q), 0.5);
  q.input_mean[7][0] += 0.5;
  EXPECT_EQ(scheduling_change(s.p, q), 0.25);
  // The terminal state is not part of the scheduling's change (29).
  q.state_mean[10][0] += 10;
  q.state_cov[10](1, 1) += 10;
  EXPECT_EQ(scheduling_change(s.p, q), 0.25);
}

// (28) and (31) evaluate the model where the scheduling says: each stage's data are a
// propagation step of their own from p(i).
TEST(Scheduling, RestAndPredictionEvaluateTheModelAtTheScheduling) {
  SimulatedScheduling s(MomentMethod::exact);
  Scheduler scheduler(s.propagator, MomentMethod::exact);
  Propagator check(s.vdp.system, 10);
  StageLinearization expected = check.make_stage();
  VectorXd next(2);
  MatrixXd next_cov(2, 2);

  Scheduling rest = make_scheduling(s.propagator);
  scheduler.at_rest(kVdpState, s.propagator, rest);
  for (std::size_t i = 0; i < 10; ++i) {
    EXPECT_EQ(rest.state_mean[i], kVdpState);
    EXPECT_EQ(rest.input_mean[i], VectorXd::Zero(1));
    EXPECT_EQ(rest.state_cov[i], MatrixXd::Zero(2, 2));
    check.step(MomentMethod::exact, kVdpState, MatrixXd::Zero(2, 2), VectorXd::Zero(1), expected,
               next, next_cov);
    EXPECT_EQ(rest.model[i].nominal, expected.nominal);
    EXPECT_EQ(rest.model[i].gp.mean, expected.gp.mean);
  }

  MatrixXd predicted(2, 11);
  for (Index i = 0; i <= 10; ++i) predicted.col(i) << 0.1 * double(i), -0.05 * double(i);
  Scheduling accelerated = make_scheduling(s.propagator);
  scheduler.on_prediction(predicted, s.simulation, s.propagator, accelerated);
  for (std::size_t i = 0; i < 10; ++i) {
    EXPECT_EQ(accelerated.state_mean[i], predicted.col(Index(i)));
    EXPECT_EQ(accelerated.state_cov[i], s.simulation.state_cov[i]);
    EXPECT_EQ(accelerated.input_mean[i], s.simulation.input_mean[i]);
    check.step(MomentMethod::exact, accelerated.state_mean[i], accelerated.state_cov[i],
               accelerated.input_mean[i], expected, next, next_cov);
    EXPECT_EQ(accelerated.model[i].gp.mean, expected.gp.mean);
    EXPECT_EQ(accelerated.model[i].gp.cov, expected.gp.cov);
  }
}

// (23) is the model the propagation linearises: at the scheduling, the QP's dynamics give the
// simulation's next mean, with the GP term (LPV-EM) or without it (the nominal model).
TEST(LpvQpBuilder, DynamicsReproduceThePropagatedMeansAtTheScheduling) {
  SimulatedScheduling s(MomentMethod::exact);
  LpvQpBuilder builder(s.vdp.problem, MomentMethod::exact, false);
  qp::StageQp qp = builder.make_qp();
  const MatrixXd reference = vdp_reference(10);
  const LpvQpBuild first = builder.build(s.p, kVdpState, reference, qp);
  EXPECT_TRUE(first.finite);
  EXPECT_TRUE(first.dynamics_changed);  // from the zero matrices of make_qp()
  EXPECT_EQ(qp.x0, kVdpState);
  for (std::size_t i = 0; i < 10; ++i) {
    const qp::Stage& st = qp.stages[i];
    const VectorXd next = st.A * s.p.state_mean[i] + st.B * s.p.input_mean[i] + st.c;
    EXPECT_LT((next - s.simulation.state_mean[i + 1]).cwiseAbs().maxCoeff(), 1e-12) << i;
  }
  EXPECT_FALSE(builder.build(s.p, kVdpState, reference, qp).dynamics_changed);

  builder.build(s.p, kVdpState, reference, qp, QpDynamics::nominal_model);
  const GpSystem& sys = s.vdp.system;
  for (std::size_t i = 0; i < 10; ++i) {
    const qp::Stage& st = qp.stages[i];
    const VectorXd next = st.A * s.p.state_mean[i] + st.B * s.p.input_mean[i] + st.c;
    const VectorXd f =
        s.simulation.state_mean[i + 1] - sys.gp_output_matrix() * s.simulation.stage[i].gp.mean;
    EXPECT_LT((next - f).cwiseAbs().maxCoeff(), 1e-12) << i;
  }
}

// LPV-Taylor (13): A = ∂f/∂w + Bd ∂μGP/∂w, checked against central differences of the mean
// map w ↦ f(w) + Bd μGP(S w).
TEST(LpvQpBuilder, TaylorDynamicsAreTheGradientOfTheMeanMap) {
  SimulatedScheduling s(MomentMethod::taylor);
  LpvQpBuilder builder(s.vdp.problem, MomentMethod::taylor, false);
  qp::StageQp qp = builder.make_qp();
  builder.build(s.p, kVdpState, vdp_reference(10), qp);
  const GpSystem& sys = s.vdp.system;
  auto mean_map = [&](const VectorXd& w) {
    VectorXd next(2), z(2);
    NominalLinearizationTpl<double> lin(sys.nominal());
    MatrixXd jac(2, 3);
    const VectorXd x = w.head(2), u = w.tail(1);
    lin.linearize(x, u, next, jac);
    sys.gp().mean(sys.gp_input_selection() * w, z);
    return VectorXd(next + sys.gp_output_matrix() * z);
  };
  for (std::size_t i : {0u, 4u, 9u}) {
    VectorXd w(3);
    w << s.p.state_mean[i], s.p.input_mean[i];
    MatrixXd fd(2, 3);
    const double h = 1e-6;
    for (Index k = 0; k < 3; ++k) {
      VectorXd up = w, down = w;
      up[k] += h, down[k] -= h;
      fd.col(k) = (mean_map(up) - mean_map(down)) / (2 * h);
    }
    MatrixXd a(2, 3);
    a << qp.stages[i].A, qp.stages[i].B;
    EXPECT_LT((a - fd).cwiseAbs().maxCoeff(), 1e-6) << "stage " << i;
  }
}

// (25) and (26): the cost's linear term −2CᵀQ r(i), and every row tightened with the
// scheduling's covariance by the chance constraint's own bound.
TEST(LpvQpBuilder, CostAndTightenedRowsFollowTheScheduling) {
  SimulatedScheduling s(MomentMethod::exact);
  const MpcProblem& problem = s.vdp.problem;
  LpvQpBuilder builder(problem, MomentMethod::exact, false);
  qp::StageQp qp = builder.make_qp();
  const MatrixXd reference = vdp_reference(10);
  builder.build(s.p, kVdpState, reference, qp);
  const MatrixXd& q = problem.state_weight();
  for (Index i = 1; i < 10; ++i)
    EXPECT_LT((qp.stages[std::size_t(i)].q + 2 * q * reference.col(i - 1)).norm(), 1e-14);
  EXPECT_LT((qp.terminal.q + 2 * q * reference.col(9)).norm(), 1e-14);

  const ChanceConstraint& in = *problem.input_constraints();
  const ChanceConstraint& st = *problem.state_constraints();
  const MatrixXd& k = s.vdp.system.feedback_gain();
  for (std::size_t i = 0; i < 10; ++i) {
    const MatrixXd input_cov = k * s.p.state_cov[i] * k.transpose();
    // The input box u ∈ [−3, 3]: rows 0 (u ≤ 3) and 1 (−u ≤ 3).
    EXPECT_DOUBLE_EQ(qp.stages[i].u_upper[0], in.tightened_bound(0, input_cov));
    EXPECT_DOUBLE_EQ(qp.stages[i].u_lower[0], -in.tightened_bound(1, input_cov));
    if (i == 0) continue;  // Σx(0) = 0: no back-off
    EXPECT_LT(qp.stages[i].u_upper[0], 3.0);
    EXPECT_DOUBLE_EQ(qp.stages[i].x_upper[0], st.tightened_bound(0, s.p.state_cov[i]));
    // The state polytope's rows are general rows (the second bounds x1 and x2).
    for (Index r = 0; r < st.rows(); ++r) {
      if (st.polytope().axis_of_row(r) < 0) {
        EXPECT_DOUBLE_EQ(qp.stages[i].upper[qp.stages[i].upper.size() - 1],
                         st.tightened_bound(r, s.p.state_cov[i]));
      }
    }
  }
  EXPECT_EQ(builder.chance_level_capped().size(), 11u);
}

TEST(LpvQpBuilder, OverflowingSchedulingIsReportedNotFinite) {
  SimulatedScheduling s(MomentMethod::exact);
  LpvQpBuilder builder(s.vdp.problem, MomentMethod::exact, false);
  qp::StageQp qp = builder.make_qp();
  s.p.model[4].nominal[0] = kInf;
  EXPECT_FALSE(builder.build(s.p, kVdpState, vdp_reference(10), qp).finite);
}

// The merit against an independent computation: (20) by MpcProblem::cost and the ℓ1
// violation of a state box by the batch form of a linear system (Σx = 0: no back-off).
TEST(LpvMerit, IsTheCostPlusThePenaltyOfTheViolations) {
  LinearCase c;
  c.constrain_to_an_unreachable_state_box();
  Propagator propagator(c.system, c.np);
  Trajectory t = propagator.make_trajectory();
  MatrixXd plan = MatrixXd::Constant(1, c.np, 0.2);
  ASSERT_EQ(propagator.propagate(MomentMethod::exact, c.x0, plan, t), PropagationStatus::success);
  const LinearBatch batch(c.a, c.b, c.np);
  const VectorXd x = batch.phi * c.x0 + batch.gamma * Eigen::Map<const VectorXd>(plan.data(), c.np);
  double violation = 0;
  for (Index j = 0; j < x.size(); ++j) violation += std::max(0.0, std::abs(x[j]) - 0.1);
  ASSERT_GT(violation, 1.0);
  const InputLimiter limits(c.problem);
  LpvMerit merit(c.problem, 100.0);
  EXPECT_NEAR(merit.tracking_cost(t, c.reference), c.problem.cost(t, c.reference), 1e-12);
  EXPECT_NEAR(merit.constraint_violation(t), violation, 1e-12);
  EXPECT_NEAR(merit(t, c.reference, limits), c.problem.cost(t, c.reference) + 100.0 * violation,
              1e-9);
  LpvMerit cost_only(c.problem, 0.0);
  EXPECT_NEAR(cost_only(t, c.reference, limits), c.problem.cost(t, c.reference), 1e-12);
  t.state_mean[3][0] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(merit(t, c.reference, limits), kInf);
}

TEST(InputLimiter, ProjectsOntoTheRateLimitsThenTheBoxAndRemembersTheInput) {
  LinearCase c;
  c.problem.set_input_constraints(
      Polytope::box(VectorXd::Constant(1, -1.1), VectorXd::Constant(1, 1.1)), 0.95);
  c.problem.set_input_rate_limits(VectorXd::Constant(1, 0.2));
  InputLimiter limiter(c.problem);
  EXPECT_EQ(limiter.lower()[0], -1.1);
  EXPECT_EQ(limiter.upper()[0], 1.1);
  VectorXd u = VectorXd::Constant(1, 2.0);
  limiter.limit(u);  // u(k−1) unknown: the box alone
  EXPECT_EQ(u[0], 1.1);
  u[0] = -1.0;
  limiter.limit(u);  // within 0.2 of 1.1
  EXPECT_DOUBLE_EQ(u[0], 0.9);
  limiter.set_previous_input(VectorXd::Constant(1, 1.05));
  u[0] = 3.0;
  limiter.limit(u);  // 1.25 by the rate, 1.1 by the box
  EXPECT_EQ(u[0], 1.1);
  limiter.forget_previous_input();
  u[0] = -3.0;
  limiter.limit(u);
  EXPECT_EQ(u[0], -1.1);
  EXPECT_THROW(limiter.set_previous_input(VectorXd::Zero(2)), std::invalid_argument);
  EXPECT_THROW(limiter.set_previous_input(VectorXd::Constant(1, kInf)), std::invalid_argument);
}

TEST(InputLimiter, RateViolationIsTheL1ExcessOverDelta) {
  LinearCase c;
  c.problem.set_input_rate_limits(VectorXd::Constant(1, 0.2));
  InputLimiter limiter(c.problem);
  std::vector<VectorXd> inputs(4, VectorXd::Zero(1));
  inputs[0][0] = 1.0, inputs[1][0] = 1.5, inputs[2][0] = 1.6, inputs[3][0] = 1.0;
  // u(k−1) unknown: the first move is free; 0.3 + 0 + 0.4.
  EXPECT_NEAR(limiter.rate_violation(inputs), 0.7, 1e-15);
  limiter.set_previous_input(VectorXd::Constant(1, 0.5));  // the first move adds 0.3
  EXPECT_NEAR(limiter.rate_violation(inputs), 1.0, 1e-15);
  // The Riccati recursion takes no rows across stages; condensing does.
  qp::RiccatiSolver riccati;
  qp::CondensingSolver condensing;
  EXPECT_FALSE(limiter.attach(riccati));
  EXPECT_TRUE(limiter.attach(condensing));
  LinearCase unlimited;
  EXPECT_TRUE(InputLimiter(unlimited.problem).attach(riccati));
  EXPECT_EQ(InputLimiter(unlimited.problem).rate_violation(inputs), 0.0);
}

TEST(LineSearch, TrialsHalveTheStepFromTheQpPlan) {
  const MatrixXd base = (MatrixXd(1, 3) << 1.0, 2.0, 3.0).finished();
  const MatrixXd target = (MatrixXd(1, 3) << 0.1, 0.3, 0.7).finished();
  LineSearch search(4, 1e-3, base);
  search.start(base);
  EXPECT_EQ(search.trials(), 4);
  MatrixXd plan(1, 3);
  search.trial_plan(0, target, plan);
  EXPECT_EQ(plan, target);  // the QP's plan itself, not base + 1·(target − base)
  for (int k = 1; k < 4; ++k) {
    const double alpha = std::pow(0.5, k);
    EXPECT_EQ(LineSearch::step_length(k), alpha);
    search.trial_plan(k, target, plan);
    EXPECT_LT((plan - (1 - alpha) * base - alpha * target).cwiseAbs().maxCoeff(), 1e-15);
  }
  EXPECT_EQ(search.base(), base);
  EXPECT_EQ(LineSearch(0, 1e-3, base).trials(), 1);
}

TEST(LineSearch, AcceptsADecreaseOrAContractingFullStep) {
  const MatrixXd base = MatrixXd::Zero(1, 3);
  const LineSearch search(4, 1e-3, base);
  EXPECT_TRUE(search.accepts(2, 9.0, 5.0, 10.0, 0.1));     // the merit decreases
  EXPECT_FALSE(search.accepts(2, 11.0, 1e-4, 10.0, 0.1));  // a short step must decrease it
  EXPECT_TRUE(search.accepts(0, 11.0, 0.05, 10.0, 0.1));   // the full step contracts
  EXPECT_TRUE(search.accepts(0, 11.0, 5e-4, 10.0, -1));    // below εp
  EXPECT_FALSE(search.accepts(0, 11.0, 0.05, 10.0, -1));   // −1: no step contracts
  EXPECT_TRUE(LineSearch(0, 1e-3, base).accepts(0, kInf, kInf, 0.0, -1));  // always
}

}  // namespace
}  // namespace gpmpc

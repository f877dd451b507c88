// Input-rate limits from MpcProblem through LPV-MPC to the condensing and multiple-shooting
// solvers: the plan against the dense solver on the condensed problem built independently (the
// batch form of a linear system) with the rate rows written in the inputs; the two solvers
// against each other on random stage QPs; a free first move as no row (the dual active set
// with infinite row bounds); a closed loop whose applied changes stay within δ where the
// unlimited loop's do not; the projection of fallback inputs; setup errors.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>

#include "gpmpc/mpc/lpv_mpc.hpp"
#ifdef GPMPC_WITH_IPOPT
#include "gpmpc/mpc/nmpc.hpp"
#endif
#include "gpmpc/qp/cholmod/solver.hpp"
#include "gpmpc/qp/cholmod/stage_solver.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/multiple_shooting.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/sim/closed_loop.hpp"
#include "gpmpc/sim/lpv_mpc_adapter.hpp"
#include "support/mpc_setups.hpp"
#include "support/qp_checks.hpp"
#include "support/random_qp.hpp"
#include "support/vanderpol_loop.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;
using test::inf_norm;

constexpr double kInf = std::numeric_limits<double>::infinity();

VectorXd flat(const MatrixXd& m) { return Eigen::Map<const VectorXd>(m.data(), m.size()); }

std::unique_ptr<qp::StageQpSolver> multiple_shooting() {
  return std::make_unique<qp::MultipleShootingSolver>();
}

// The stage solvers that take rate rows: condensing (the default, null) and multiple shooting.
constexpr const char* kRateSolvers[] = {"condensing (default)", "multiple shooting"};
std::unique_ptr<qp::StageQpSolver> rate_solver(int kind) {
  return kind == 0 ? nullptr : multiple_shooting();
}

/// The largest |u(k)[c] − u(k−1)[c]| of the columns of `inputs`, with u(−1) = `before`.
double largest_change(const MatrixXd& inputs, const VectorXd& before) {
  double change = (inputs.col(0) - before).cwiseAbs().maxCoeff();
  for (Index k = 1; k < inputs.cols(); ++k)
    change = std::max(change, (inputs.col(k) - inputs.col(k - 1)).cwiseAbs().maxCoeff());
  return change;
}

/// LinearCase with the input box |u| ≤ 0.6 and the rate limit δ: the tracking QP (20) (no GP:
/// Σx = 0, nothing tightened) in U from the batch form, with the box as bounds and the rate
/// rows written in U, for the dense solver. `previous`: the first move's row (empty: none).
struct RateLimitedLinearCase : LinearCase {
  double box = 0.6, delta;
  explicit RateLimitedLinearCase(double rate) : delta(rate) {
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(1, -box), VectorXd::Constant(1, box)), 0.95);
    problem.set_input_rate_limits(VectorXd::Constant(1, delta));
  }
  VectorXd reference_plan(const VectorXd& previous) const {
    MatrixXd h;
    VectorXd lin;
    condensed(h, lin);
    const Index first = previous.size() > 0 ? 1 : 0, m = np - 1 + first;
    qp::dense::Qp d = qp::dense::Qp::sized(np, m);
    d.H = h;
    d.f = -lin;
    d.lb.setConstant(-box);
    d.ub.setConstant(box);
    if (first) {
      d.A(0, 0) = 1;
      d.lower[0] = previous[0] - delta;
      d.upper[0] = previous[0] + delta;
    }
    for (Index i = 0; i + 1 < np; ++i) {
      d.A(first + i, i + 1) = 1;
      d.A(first + i, i) = -1;
      d.lower[first + i] = -delta;
      d.upper[first + i] = delta;
    }
    qp::dense::Solver solver(d);
    EXPECT_EQ(solver.solve(), qp::Status::optimal);
    return solver.result().x;
  }
};

TEST(RateLimitedLpvMpc, PlanIsTheCondensedQpWithTheRateRowsInTheInputs) {
  for (int kind : {0, 1}) {
    SCOPED_TRACE(kRateSolvers[kind]);
    RateLimitedLinearCase c(0.05);
    // Without the limits the plan moves faster than δ (so the rows are binding).
    RateLimitedLinearCase free_case(kInf);
    LpvMpc unlimited(free_case.problem);
    EXPECT_GT(largest_change(unlimited.step(c.x0, c.reference).plan, VectorXd::Constant(1, 0.1)),
              4 * c.delta);

    LpvMpc lpv(c.problem, {}, rate_solver(kind));
    lpv.set_previous_input(VectorXd::Constant(1, 0.1));
    const LpvResult& r = lpv.step(c.x0, c.reference);
    ASSERT_EQ(r.status, LpvStatus::converged);
    const VectorXd expected = c.reference_plan(VectorXd::Constant(1, 0.1));
    const double tol = 1e-7 * (1 + expected.cwiseAbs().maxCoeff());
    EXPECT_LE((flat(r.plan) - expected).cwiseAbs().maxCoeff(), tol);
    EXPECT_LE(largest_change(r.plan, VectorXd::Constant(1, 0.1)), c.delta + 1e-9);
    EXPECT_NEAR(r.input[0], expected[0], tol);
    // The plan is the QP's (the merit's rate penalty is zero on it): its merit is its cost (20).
    EXPECT_NEAR(r.merit, c.problem.cost(lpv.prediction(), c.reference), 1e-9 * (1 + r.merit));
  }
}

TEST(RateLimitedLpvMpc, FirstMoveIsFreeUntilAnInputIsAppliedAndAfterReset) {
  for (int kind : {0, 1}) {
    SCOPED_TRACE(kRateSolvers[kind]);
    RateLimitedLinearCase c(0.05);
    LpvMpc lpv(c.problem, {}, rate_solver(kind));
    auto plan_error = [&](const VectorXd& expected) {
      return (flat(lpv.step(c.x0, c.reference).plan) - expected).cwiseAbs().maxCoeff();
    };
    const VectorXd free_plan = c.reference_plan(VectorXd());
    ASSERT_GT(std::abs(free_plan[0]), 2 * c.delta);  // not limited against a zero input either
    EXPECT_LE(plan_error(free_plan), 1e-7);
    // A previous input set by the user limits the next first move.
    const VectorXd previous = VectorXd::Constant(1, free_plan[0] > 0 ? free_plan[0] - 0.3 : 0.3);
    const VectorXd limited = c.reference_plan(previous);
    ASSERT_GT(std::abs(limited[0] - free_plan[0]), 0.1);
    lpv.set_previous_input(previous);
    EXPECT_LE(plan_error(limited), 1e-7);
    // Then the input it applied does, at a new state.
    const VectorXd applied = VectorXd::Constant(1, limited[0]);
    c.x0 << 0.2, 0.6;
    const VectorXd free_there = c.reference_plan(VectorXd()),
                   limited_there = c.reference_plan(applied);
    ASSERT_GT(std::abs(free_there[0] - limited_there[0]), 1e-3);
    EXPECT_LE(plan_error(limited_there), 1e-7);
    // reset() forgets it: the first move is free again.
    lpv.reset();
    EXPECT_LE(plan_error(free_there), 1e-7);
  }
}

// A u(k−1) outside the box: within δ of it the QP still has a box point; farther, the QP is
// infeasible and the nearest box point is applied.
TEST(RateLimitedLpvMpc, PreviousInputOutsideTheBoxGivesTheNearestFeasibleInput) {
  for (int kind : {0, 1}) {
    SCOPED_TRACE(kRateSolvers[kind]);
    RateLimitedLinearCase c(0.05);
    LpvMpc lpv(c.problem, {}, rate_solver(kind));
    lpv.set_previous_input(VectorXd::Constant(1, 0.62));
    const LpvResult& near = lpv.step(c.x0, c.reference);
    EXPECT_EQ(near.status, LpvStatus::converged);
    EXPECT_LE(near.input[0], c.box);
    EXPECT_LE(std::abs(near.input[0] - 0.62), c.delta + 1e-9);
    lpv.reset();
    lpv.set_previous_input(VectorXd::Constant(1, 2.0));
    const LpvResult& far = lpv.step(c.x0, c.reference);
    EXPECT_EQ(far.status, LpvStatus::qp_failed);
    EXPECT_EQ(far.qp_status, qp::Status::infeasible);
    EXPECT_EQ(far.input[0], c.box);
    // The applied plan is the zero plan of the cold start: its merit carries the ℓ1 penalty of
    // its first move, |0 − 2| − δ.
    EXPECT_EQ(far.plan.cwiseAbs().maxCoeff(), 0.0);
    const double penalty = LpvSettings{}.constraint_penalty * (2.0 - c.delta);
    EXPECT_NEAR(far.merit, c.problem.cost(lpv.prediction(), c.reference) + penalty, 1e-9 * penalty);
  }
}

// A fallback (here the held plan of an invalid measurement) is projected onto the rate limit.
TEST(RateLimitedLpvMpc, HeldPlanOfAnInvalidMeasurementIsProjectedOntoTheRateLimit) {
  for (int kind : {0, 1}) {
    SCOPED_TRACE(kRateSolvers[kind]);
    RateLimitedLinearCase c(0.05);
    LpvMpc lpv(c.problem, {}, rate_solver(kind));
    const double applied = lpv.step(c.x0, c.reference).input[0];
    const double previous = applied > 0 ? applied - 0.3 : applied + 0.3;
    lpv.set_previous_input(VectorXd::Constant(1, previous));
    VectorXd bad = c.x0;
    bad[0] = std::nan("");
    const LpvResult& held = lpv.step(bad, c.reference);
    EXPECT_EQ(held.status, LpvStatus::invalid_input);
    EXPECT_NEAR(std::abs(held.input[0] - previous), c.delta, 1e-12);
    EXPECT_LE(std::abs(held.input[0]), c.box);
  }
}

// The Van der Pol loop (nonlinear, GP): every applied change within δ, from the plant's
// initial input on, iterated and as the real-time iteration; the unlimited loop's largest
// change is several δ.
TEST(RateLimitedLpvMpc, ClosedLoopAppliesChangesWithinTheLimit) {
  for (int kind : {0, 1}) {
    SCOPED_TRACE(kRateSolvers[kind]);
    const double delta = 0.15;
    ClosedLoopSettings s;
    s.steps = 40;
    const VectorXd x0 = (VectorXd(2) << 0.8, -0.4).finished();
    const VectorXd u0 = VectorXd::Zero(1);
    VanDerPolLoop unlimited_loop;
    LpvMpc unlimited(unlimited_loop.setup.problem);
    const ClosedLoopResult free_run = run_closed_loop(
        unlimited_loop.plant, make_controller(unlimited), VanDerPolLoop::reference, x0, s);
    EXPECT_GT(largest_change(free_run.log.inputs, u0), 3 * delta);

    LpvSettings real_time_iteration;
    real_time_iteration.max_iterations = 1;  // one QP per step from the shifted plan
    for (const LpvSettings& settings : {LpvSettings{}, real_time_iteration}) {
      VanDerPolLoop loop;
      loop.setup.problem.set_input_rate_limits(VectorXd::Constant(1, delta));
      LpvMpc lpv(loop.setup.problem, settings, rate_solver(kind));
      lpv.set_previous_input(u0);
      const ClosedLoopResult run =
          run_closed_loop(loop.plant, make_controller(lpv), VanDerPolLoop::reference, x0, s);
      ASSERT_TRUE(run.log.completed);
      EXPECT_LE(largest_change(run.log.inputs, u0), delta * (1 + 1e-12))
          << "nloop " << settings.max_iterations;
      EXPECT_LE(run.log.inputs.cwiseAbs().maxCoeff(), 3.0);
      EXPECT_EQ(run.metrics.controller_failures, 0);
    }
  }
}

TEST(RateLimitedLpvMpc, SetupErrorsNameTheProblem) {
  LinearCase c;
  EXPECT_THROW(c.problem.set_input_rate_limits(VectorXd::Constant(2, 1.0)), std::invalid_argument);
  EXPECT_THROW(c.problem.set_input_rate_limits(VectorXd::Constant(1, -0.1)), std::invalid_argument);
  EXPECT_THROW(c.problem.set_input_rate_limits(VectorXd::Constant(1, std::nan(""))),
               std::invalid_argument);
  c.problem.set_input_rate_limits(VectorXd::Constant(1, kInf));  // unlimited: no limits
  EXPECT_FALSE(c.problem.has_input_rate_limits());
  EXPECT_NO_THROW(LpvMpc(c.problem, {}, std::make_unique<qp::CondensingSolver>()));
  c.problem.set_input_rate_limits(VectorXd::Constant(1, 0.0));  // δ = 0: constant input
  EXPECT_TRUE(c.problem.has_input_rate_limits());
  EXPECT_NO_THROW(LpvMpc(c.problem));  // the default: the condensing solver
  EXPECT_NO_THROW(LpvMpc(c.problem, {}, std::make_unique<qp::CondensingSolver>()));
  try {
    LpvMpc lpv(c.problem, {}, std::make_unique<qp::RiccatiSolver>());
    ADD_FAILURE() << "the Riccati solver cannot take rate limits";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("rate limits"), std::string::npos) << e.what();
  }
  LpvMpc lpv(c.problem, {}, multiple_shooting());
  EXPECT_THROW(lpv.set_previous_input(VectorXd::Zero(2)), std::invalid_argument);
  EXPECT_THROW(lpv.set_previous_input(VectorXd::Constant(1, kInf)), std::invalid_argument);
  // δ = 0 from a known input: the whole plan holds it.
  lpv.set_previous_input(VectorXd::Constant(1, 0.25));
  const LpvResult& r = lpv.step(c.x0, c.reference);
  EXPECT_LE((r.plan.array() - 0.25).abs().maxCoeff(), 1e-9);
}

#ifdef GPMPC_WITH_IPOPT
// The NMPC reference's program (22) has no rate rows: it refuses the problem, not ignores it.
TEST(RateLimitedLpvMpc, NmpcReferenceRefusesRateLimitedProblems) {
  LinearCase c;
  EXPECT_NO_THROW(NmpcController(c.problem));
  c.problem.set_input_rate_limits(VectorXd::Constant(1, 0.1));
  EXPECT_THROW(NmpcController(c.problem), std::invalid_argument);
}
#endif

// A MultipleShootingSolver given to a problem without limits solves that problem (its own
// limits are replaced), as the Condensing solver does.
TEST(RateLimitedLpvMpc, SolverTakesTheProblemsLimitsOrNone) {
  LinearCase c;
  qp::RateLimits rates;
  rates.delta = VectorXd::Constant(1, 0.01);
  LpvMpc lpv(c.problem, {}, std::make_unique<qp::MultipleShootingSolver>(rates));
  EXPECT_LE((flat(lpv.step(c.x0, c.reference).plan) - c.lq_solution()).cwiseAbs().maxCoeff(), 1e-9);
}

// ---- the solvers' side ----------------------------------------------------------------------

// A free first move keeps its rows with infinite bounds: the dual active set never activates
// them, so the solution is that of the problem without them.
TEST(RateLimitRows, FreeFirstMoveSolvesAsNoFirstMoveRow) {
  for (int seed = 0; seed < 3; ++seed) {
    std::mt19937_64 rng(700 + seed);
    const qp::StageQp p = qarm_stage_qp(rng, 20);
    qp::RateLimits without, free_first;
    without.delta = VectorXd::Constant(p.nu, 1.5);
    free_first = without;
    free_first.u_previous = VectorXd::Constant(p.nu, 50.0);  // not read
    free_first.first_move_free = true;
    qp::cholmod::Solver a(qp::multiple_shooting_qp(p, without));
    qp::cholmod::Solver b(qp::multiple_shooting_qp(p, free_first));
    ASSERT_EQ(a.solve(), qp::Status::optimal);
    ASSERT_EQ(b.solve(), qp::Status::optimal);
    EXPECT_EQ(b.result().x.size(), a.result().x.size());
    EXPECT_LE(inf_norm(a.result().x - b.result().x), 1e-9 * (1 + inf_norm(a.result().x)));
    const Index first_rows = b.m() - p.nu * 20;  // per component: its first move, 19 pairs
    for (Index c = 0; c < p.nu; ++c)
      EXPECT_EQ(b.result().active.rows[std::size_t(first_rows + 20 * c)], qp::Side::inactive);
  }
}

// A solver that takes rate rows: any limits before setup(); after it new values of the same
// rows only (taken by the next update, as by a fresh solver set up with them), never other
// rows or a NaN; malformed limits are a setup error.
template <typename Solver>
void expect_takes_rate_values(const qp::StageQp& p, const qp::RateLimits& limits) {
  Solver solver;
  EXPECT_TRUE(solver.set_rate_limits(limits));
  solver.setup(p);
  ASSERT_EQ(solver.solve(), qp::Status::optimal);
  qp::RateLimits other_rows = limits;
  other_rows.delta[0] = kInf;
  EXPECT_FALSE(solver.set_rate_limits(other_rows));
  qp::RateLimits nan_delta = limits;
  nan_delta.delta[1] = std::nan("");
  EXPECT_FALSE(solver.set_rate_limits(nan_delta));
  qp::RateLimits freed = limits;
  freed.first_move_free = true;
  freed.delta *= 0.5;
  EXPECT_TRUE(solver.set_rate_limits(freed));
  solver.update(p, qp::Change::vectors);
  ASSERT_EQ(solver.solve(), qp::Status::optimal);
  Solver fresh;
  ASSERT_TRUE(fresh.set_rate_limits(freed));
  fresh.setup(p);
  ASSERT_EQ(fresh.solve(), qp::Status::optimal);
  EXPECT_LE(inf_norm(solver.solution().u - fresh.solution().u),
            1e-9 * (1 + inf_norm(fresh.solution().u)));
  Solver malformed;
  ASSERT_TRUE(malformed.set_rate_limits(qp::RateLimits{VectorXd(), VectorXd(), true}));
  EXPECT_THROW(malformed.setup(p), std::invalid_argument);
}

TEST(RateLimitRows, SolversTakeTheRowsTheyCanSolve) {
  std::mt19937_64 rng(710);
  const qp::StageQp p = qarm_stage_qp(rng, 10);
  qp::RateLimits limits;
  limits.delta = VectorXd::Constant(p.nu, 1.0);
  limits.u_previous = VectorXd::Zero(p.nu);
  qp::RateLimits none;
  none.delta = VectorXd::Constant(p.nu, kInf);
  qp::RiccatiSolver riccati;
  EXPECT_FALSE(riccati.set_rate_limits(limits));
  EXPECT_TRUE(riccati.set_rate_limits(none));
  EXPECT_TRUE(riccati.set_rate_limits({}));
  expect_takes_rate_values<qp::CondensingSolver>(p, limits);
  expect_takes_rate_values<qp::MultipleShootingSolver>(p, limits);
}

// The condensing and multiple-shooting solvers on the same rate-limited stage QPs, soft rows
// among them (whose slacks are not limited): the same solution, two different forms of the QP.
TEST(RateLimitRows, CondensingAndMultipleShootingAgree) {
  for (int seed = 0; seed < 4; ++seed) {
    std::mt19937_64 rng(720 + seed);
    qp::StageQp p = qarm_stage_qp(rng, 15);
    if (seed % 2 == 1)  // soft polytopic rows
      for (qp::Stage& st : p.stages)
        if (st.D.rows() > 0) {
          st.soft_linear = VectorXd::Constant(st.D.rows(), 5.0);
          st.soft_quadratic = VectorXd::Constant(st.D.rows(), 1.0);
        }
    qp::RateLimits limits;
    limits.delta = VectorXd::Constant(p.nu, 0.4);
    limits.delta[0] = kInf;  // one component unlimited
    limits.u_previous = VectorXd::Constant(p.nu, 0.2);
    qp::CondensingSolver condensing;
    qp::MultipleShootingSolver ms;
    ASSERT_TRUE(condensing.set_rate_limits(limits));
    ASSERT_TRUE(ms.set_rate_limits(limits));
    condensing.setup(p);
    ms.setup(p);
    ASSERT_EQ(condensing.solve(), qp::Status::optimal) << "seed " << seed;
    ASSERT_EQ(ms.solve(), qp::Status::optimal) << "seed " << seed;
    const VectorXd& u = condensing.solution().u;
    EXPECT_LE(inf_norm(u - ms.solution().u), 1e-7 * (1 + inf_norm(u))) << "seed " << seed;
    EXPECT_NEAR(condensing.solution().objective, ms.solution().objective,
                1e-7 * (1 + std::abs(ms.solution().objective)));
    // The rows bind: the unlimited solution moves faster somewhere.
    qp::CondensingSolver free;
    free.setup(p);
    ASSERT_EQ(free.solve(), qp::Status::optimal);
    EXPECT_GT(inf_norm(free.solution().u - u), 1e-3) << "seed " << seed;
  }
}

}  // namespace
}  // namespace gpmpc

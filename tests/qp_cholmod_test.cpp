// Tests of the CHOLMOD-based dual active-set solver for general sparse QPs (qp/cholmod/) and of
// the multiple-shooting form with input-rate rows (qp/multiple_shooting.hpp): solutions checked
// against known KKT points and the KKT conditions, the dense solver on the same problems, the
// Riccati and condensing solvers on stage QPs, and the dense solver on condensed problems with
// the rate rows written in the inputs; warm starts, statuses, and what allocates after setup.
// Ipopt on random sparse QPs: qp_ipopt_test.cpp.

// clang-format off
#include "support/eigen_no_malloc.hpp"  // must precede every Eigen include
// clang-format on

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "gpmpc/qp/cholmod/solver.hpp"
#include "gpmpc/qp/cholmod/stage_solver.hpp"
#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/multiple_shooting.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "support/no_allocation_scope.hpp"
#include "support/qp_checks.hpp"
#include "support/random_qp.hpp"

namespace gpmpc::qp {
namespace {

using test::inf_norm;
using test::kkt_holds;

::testing::AssertionResult kkt_holds(const cholmod::Qp& qp, const cholmod::Result& r, double tol) {
  return test::kkt_holds(qp.to_dense(), r.x, r.y_bounds, r.y_rows, tol);
}

/// A stage QP whose multiple-shooting Hessian is positive definite (no cross term: a random S
/// can make a stage block [Q Sᵀ; S R] indefinite while the condensed Hessian stays definite).
StageQp random_definite_stage_qp(std::mt19937_64& rng, Index nx, Index nu, Index N) {
  test::RandomStageSettings o;
  o.cross_term = false;
  StageQp p = test::random_stage_qp(rng, nx, nu, N, o);
  for (Stage& s : p.stages) s.Q += 0.1 * MatrixXd::Identity(nx, nx);
  return p;
}

TEST(CholmodSolver, UnconstrainedSolutionIsMinusHinvF) {
  std::mt19937_64 rng(1);
  test::KnownQpSettings none;
  none.p_upper = none.p_lower = none.p_weak = none.p_equality = 0.0;
  none.p_infinite = 1.0;
  const test::KnownSparseQp k = test::random_known_sparse_qp(rng, 80, 0, 3, 2, none);
  cholmod::Solver solver(k.qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const VectorXd expected = MatrixXd(k.qp.H).llt().solve(-k.qp.f);
  EXPECT_LE(inf_norm(solver.result().x - expected), 1e-12 * (1.0 + inf_norm(expected)));
  EXPECT_EQ(solver.result().iterations, 1);
}

TEST(CholmodSolver, RandomSparseQpsReachTheirKnownSolution) {
  for (int seed = 0; seed < 20; ++seed) {
    std::mt19937_64 rng(100 + seed);
    const test::KnownSparseQp k = test::random_known_sparse_qp(rng, 120, 60, 4, 2);
    cholmod::Solver solver(k.qp);
    ASSERT_EQ(solver.solve(), Status::optimal) << "seed " << seed;
    const cholmod::Result& r = solver.result();
    EXPECT_TRUE(kkt_holds(k.qp, r, 1e-8)) << "seed " << seed;
    EXPECT_LE(inf_norm(r.x - k.x), 1e-7 * (1.0 + inf_norm(k.x))) << "seed " << seed;
    const double J = 0.5 * k.x.dot(k.qp.H * k.x) + k.qp.f.dot(k.x);
    EXPECT_NEAR(r.objective, J, 1e-9 * (1.0 + std::abs(J))) << "seed " << seed;
  }
}

// The same dual iteration on the same data: the dense solver takes the same decisions, so the
// active sets and iteration counts agree, and the solutions to rounding.
TEST(CholmodSolver, TakesTheDenseSolversStepsOnDenseProblems) {
  for (int seed = 0; seed < 10; ++seed) {
    std::mt19937_64 rng(200 + seed);
    test::KnownQpSettings o;
    o.duplicated_rows = 3;  // redundant rows: the null-space steps
    const test::KnownQp k = test::random_known_qp(rng, 30, 40, o);
    dense::Solver reference(k.qp);
    cholmod::Solver solver(cholmod::Qp::from_dense(k.qp));
    ASSERT_EQ(reference.solve(), Status::optimal);
    ASSERT_EQ(solver.solve(), Status::optimal) << "seed " << seed;
    EXPECT_EQ(solver.result().iterations, reference.result().iterations) << "seed " << seed;
    EXPECT_EQ(solver.result().active.bounds, reference.result().active.bounds);
    EXPECT_EQ(solver.result().active.rows, reference.result().active.rows);
    EXPECT_LE(inf_norm(solver.result().x - reference.result().x),
              1e-9 * (1.0 + inf_norm(reference.result().x)))
        << "seed " << seed;
  }
}

// From the optimal active set: at most two iterations (one more when a weakly active
// constraint of the set is dropped as dependent), the same as the dense solver's.
TEST(CholmodSolver, WarmStartFromTheOptimalActiveSetTakesAtMostTwoIterations) {
  std::mt19937_64 rng(3);
  const test::KnownSparseQp k = test::random_known_sparse_qp(rng, 150, 80, 3, 2);
  cholmod::Solver solver(k.qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const cholmod::Result cold = solver.result();
  ASSERT_GT(cold.iterations, 10);
  ASSERT_EQ(solver.solve(cold.active), Status::optimal);
  EXPECT_LE(solver.result().iterations, 2);
  dense::Solver reference(k.qp.to_dense());
  ASSERT_EQ(reference.solve(cold.active), Status::optimal);
  EXPECT_EQ(solver.result().iterations, reference.result().iterations);
  EXPECT_LE(inf_norm(solver.result().x - cold.x), 1e-10 * (1.0 + inf_norm(cold.x)));
  // A wrong guess (every lower bound) is repaired by the iterations.
  ActiveSet wrong = cold.active;
  std::fill(wrong.bounds.begin(), wrong.bounds.end(), Side::lower);
  ASSERT_EQ(solver.solve(wrong), Status::optimal);
  EXPECT_LE(inf_norm(solver.result().x - cold.x), 1e-9 * (1.0 + inf_norm(cold.x)));
}

TEST(CholmodSolver, VectorUpdatesMatchAFreshSetup) {
  std::mt19937_64 rng(4);
  const test::KnownSparseQp a = test::random_known_sparse_qp(rng, 100, 50, 3, 2);
  cholmod::Qp b = a.qp;
  std::normal_distribution<double> n01(0.0, 1.0);
  for (Index k = 0; k < b.n(); ++k) b.f[k] += 0.3 * n01(rng);
  b.upper.array() += 0.05;
  cholmod::Solver solver(a.qp), fresh(b);
  ASSERT_EQ(solver.solve(), Status::optimal);
  solver.update(b, Change::vectors);
  ASSERT_EQ(solver.solve(solver.result().active), Status::optimal);
  ASSERT_EQ(fresh.solve(), Status::optimal);
  EXPECT_LE(inf_norm(solver.result().x - fresh.result().x),
            1e-9 * (1.0 + inf_norm(fresh.result().x)));
  EXPECT_TRUE(kkt_holds(b, solver.result(), 1e-8));
}

TEST(CholmodSolver, MatrixUpdatesOfTheSamePatternAreRefactorised) {
  std::mt19937_64 rng(5);
  const test::KnownSparseQp a = test::random_known_sparse_qp(rng, 100, 50, 3, 2);
  cholmod::Qp b = a.qp;
  b.H *= 2.0;  // the same stored entries, other values
  b.A *= -1.0;
  std::swap(b.lower, b.upper);
  b.lower = -b.lower;
  b.upper = -b.upper;
  cholmod::Solver solver(a.qp), fresh(b);
  solver.update(b, Change::all);
  ASSERT_EQ(solver.solve(), Status::optimal);
  ASSERT_EQ(fresh.solve(), Status::optimal);
  EXPECT_LE(inf_norm(solver.result().x - fresh.result().x),
            1e-10 * (1.0 + inf_norm(fresh.result().x)));
}

// solve() and update(Change::vectors) reuse CHOLMOD's workspaces: no allocation at all (malloc
// and operator new counted, in the library too).
TEST(CholmodSolver, VectorUpdatesAndSolvesDoNotAllocate) {
  std::mt19937_64 rng(6);
  const test::KnownSparseQp a = test::random_known_sparse_qp(rng, 200, 100, 3, 2);
  cholmod::Qp b = a.qp;
  b.f *= 1.1;
  cholmod::Solver solver(a.qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  ActiveSet warm = solver.result().active;
  test::NoAllocationScope scope;
  solver.update(b, Change::vectors);
  const Status cold = solver.solve();
  const Status warmed = solver.solve(warm);
  solver.update(a.qp, Change::vectors);
  const Status back = solver.solve(warm);
  warm = solver.result().active;  // same sizes: no allocation
  EXPECT_EQ(scope.stop(), 0);
  EXPECT_EQ(cold, Status::optimal);
  EXPECT_EQ(warmed, Status::optimal);
  EXPECT_EQ(back, Status::optimal);
}

TEST(CholmodSolver, InfeasibleProblemsAreReported) {
  cholmod::Qp qp = cholmod::Qp::sized(3, 2);
  qp.A.insert(0, 0) = 1.0;
  qp.A.insert(0, 1) = 1.0;
  qp.A.insert(1, 0) = 1.0;
  qp.A.insert(1, 1) = 1.0;
  qp.lower << 1.0, -qp::infinity;
  qp.upper << 1.0, 0.5;  // x₀ + x₁ = 1 and x₀ + x₁ ≤ 0.5
  cholmod::Solver solver(qp);
  EXPECT_EQ(solver.solve(), Status::infeasible);
  qp.lower[1] = 0.0;
  qp.upper[1] = 2.0;
  qp.lb[2] = 1.0;
  qp.ub[2] = 0.0;  // lower > upper on a bound
  solver.update(qp, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::infeasible);
}

TEST(CholmodSolver, IndefiniteHessianIsNotConvexUntilADefiniteOneIsTaken) {
  cholmod::Qp qp = cholmod::Qp::sized(3, 0);
  qp.H.coeffRef(0, 1) = 2.0;
  qp.H.coeffRef(1, 0) = 2.0;  // [[1, 2], [2, 1]]: eigenvalue −1
  cholmod::Solver solver(qp);
  EXPECT_EQ(solver.solve(), Status::not_convex);
  qp.H.coeffRef(0, 1) = 1e-3;
  qp.H.coeffRef(1, 0) = 1e-3;
  qp.f << 1.0, 0.0, -1.0;
  solver.update(qp, Change::all);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const VectorXd expected = MatrixXd(qp.H).llt().solve(-qp.f);
  EXPECT_LE(inf_norm(solver.result().x - expected), 1e-12);
  // Nearly singular (smallest pivot below definite_tolerance · sqrt(max H_ii)).
  qp.H.coeffRef(2, 2) = 1e-20;
  solver.update(qp, Change::all);
  EXPECT_EQ(solver.solve(), Status::not_convex);
}

TEST(CholmodSolver, RefusesBadDataAsStatusesAfterSetup) {
  std::mt19937_64 rng(7);
  const test::KnownSparseQp k = test::random_known_sparse_qp(rng, 40, 20, 3, 2);
  cholmod::Solver solver(k.qp);
  cholmod::Qp bad = k.qp;
  bad.f[3] = std::nan("");
  solver.update(bad, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  solver.update(k.qp, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::optimal);
  // Another sparsity pattern is another structure.
  cholmod::Qp other = k.qp;
  Index absent = 0;
  while (k.qp.A.coeff(0, absent) != 0.0) ++absent;
  other.A.coeffRef(0, absent) = 1.0;
  solver.update(other, Change::all);
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  solver.update(k.qp, Change::vectors);  // refused matrices stay refused
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  solver.update(k.qp, Change::all);
  EXPECT_EQ(solver.solve(), Status::optimal);
  ActiveSet wrong;
  EXPECT_EQ(solver.solve(wrong), Status::invalid_data);
}

TEST(CholmodSolver, SetupRejectsMalformedProblems) {
  cholmod::Qp qp = cholmod::Qp::sized(3, 1);
  qp.H.coeffRef(0, 1) = 0.5;  // H(1, 0) missing: not symmetric
  EXPECT_THROW(cholmod::Solver{qp}, std::invalid_argument);
  qp = cholmod::Qp::sized(3, 1);
  qp.lb.resize(2);
  EXPECT_THROW(cholmod::Solver{qp}, std::invalid_argument);
  cholmod::Solver unset;
  EXPECT_EQ(unset.solve(), Status::not_set_up);
  EXPECT_THROW(unset.update(qp, Change::vectors), std::logic_error);
}

// -- Multiple shooting --------------------------------------------------------------------

TEST(MultipleShooting, SolvesStageQpsAsTheRiccatiAndCondensingSolvers) {
  for (int seed = 0; seed < 8; ++seed) {
    std::mt19937_64 rng(300 + seed);
    const StageQp p = random_definite_stage_qp(rng, 4, 2, 25);
    RiccatiSolver riccati;
    CondensingSolver condensing;
    riccati.setup(p);
    condensing.setup(p);
    ASSERT_EQ(riccati.solve(), Status::optimal);
    ASSERT_EQ(condensing.solve(), Status::optimal);
    const cholmod::Qp ms = multiple_shooting_qp(p);
    cholmod::Solver solver(ms);
    ASSERT_EQ(solver.solve(), Status::optimal) << "seed " << seed;
    EXPECT_TRUE(kkt_holds(ms, solver.result(), 1e-8)) << "seed " << seed;
    MatrixXd X, U;
    multiple_shooting_trajectories(p, solver.result().x, X, U);
    const VectorXd u = Eigen::Map<const VectorXd>(U.data(), U.size());
    const StageSolution& ref = riccati.solution();
    EXPECT_LE(inf_norm(u - ref.u), 1e-7 * (1.0 + inf_norm(ref.u))) << "seed " << seed;
    EXPECT_LE(inf_norm(u - condensing.solution().u), 1e-7 * (1.0 + inf_norm(ref.u)));
    EXPECT_LE((X - ref.x).cwiseAbs().maxCoeff(), 1e-7 * (1.0 + ref.x.cwiseAbs().maxCoeff()));
    EXPECT_NEAR(solver.result().objective, ref.objective, 1e-8 * (1.0 + std::abs(ref.objective)));
  }
}

TEST(MultipleShooting, QarmProblemMatchesTheRiccatiSolver) {
  std::mt19937_64 rng(8);
  const StageQp p = test::qarm_stage_qp(rng, 30);
  RiccatiSolver riccati;
  riccati.setup(p);
  ASSERT_EQ(riccati.solve(), Status::optimal);
  cholmod::Solver solver(multiple_shooting_qp(p));
  ASSERT_EQ(solver.solve(), Status::optimal);
  MatrixXd X, U;
  multiple_shooting_trajectories(p, solver.result().x, X, U);
  const VectorXd u = Eigen::Map<const VectorXd>(U.data(), U.size());
  EXPECT_LE(inf_norm(u - riccati.solution().u), 1e-7 * (1.0 + inf_norm(riccati.solution().u)));
  EXPECT_NEAR(solver.result().objective, riccati.solution().objective,
              1e-9 * (1.0 + std::abs(riccati.solution().objective)));
}

/// The condensed problem of p (an independent construction: the Condenser) with the rate rows
/// written in the inputs U = (u₀, …): the reference for the multiple-shooting rate rows.
dense::Qp condensed_with_rate_rows(const StageQp& p, const RateLimits& rates) {
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  const Index nu = p.nu, N = p.horizon(), m = d.m();
  const Index extra = rate_rows(rates, N);
  d.A.conservativeResize(m + extra, Eigen::NoChange);
  d.A.bottomRows(extra).setZero();
  d.lower.conservativeResize(m + extra);
  d.upper.conservativeResize(m + extra);
  Index row = m;
  for (Index c = 0; c < nu; ++c) {
    if (rates.u_previous.size() != 0) {
      d.A(row, c) = 1.0;
      d.lower[row] = rates.u_previous[c] - rates.delta[c];
      d.upper[row++] = rates.u_previous[c] + rates.delta[c];
    }
    for (Index i = 0; i + 1 < N; ++i) {
      d.A(row, (i + 1) * nu + c) = 1.0;
      d.A(row, i * nu + c) = -1.0;
      d.lower[row] = -rates.delta[c];
      d.upper[row++] = rates.delta[c];
    }
  }
  return d;
}

TEST(MultipleShooting, RateLimitsHoldAndMatchTheCondensedProblemWithTheSameRows) {
  for (int seed = 0; seed < 6; ++seed) {
    std::mt19937_64 rng(400 + seed);
    const StageQp p = test::qarm_stage_qp(rng, 20);
    RateLimits rates;
    rates.delta = VectorXd::Constant(p.nu, 1.5);
    rates.u_previous = VectorXd::Zero(p.nu);
    // Without the limits the first inputs saturate (|u| = 10 from u_previous = 0).
    RiccatiSolver unlimited;
    unlimited.setup(p);
    ASSERT_EQ(unlimited.solve(), Status::optimal);
    ASSERT_GT(inf_norm(unlimited.solution().u.head(p.nu)), 2.0 * rates.delta[0]);

    cholmod::Solver solver(multiple_shooting_qp(p, rates));
    ASSERT_EQ(solver.solve(), Status::optimal) << "seed " << seed;
    MatrixXd X, U;
    multiple_shooting_trajectories(p, solver.result().x, X, U);
    const double tol = 1e-9 * (1.0 + rates.delta[0]);
    EXPECT_LE(inf_norm(U.col(0) - rates.u_previous), rates.delta[0] + tol);
    for (Index i = 0; i + 1 < p.horizon(); ++i)
      EXPECT_LE(inf_norm(U.col(i + 1) - U.col(i)), rates.delta[0] + tol) << "stage " << i;

    const dense::Qp reference = condensed_with_rate_rows(p, rates);
    dense::Solver dense_solver(reference);
    ASSERT_EQ(dense_solver.solve(), Status::optimal);
    const VectorXd u = Eigen::Map<const VectorXd>(U.data(), U.size());
    EXPECT_LE(inf_norm(u - dense_solver.result().x), 1e-7 * (1.0 + inf_norm(u))) << "seed " << seed;
    EXPECT_NEAR(solver.result().objective, dense_solver.result().objective,
                1e-8 * (1.0 + std::abs(dense_solver.result().objective)));
  }
}

TEST(MultipleShooting, RejectsMalformedRateLimits) {
  std::mt19937_64 rng(9);
  const StageQp p = test::qarm_stage_qp(rng, 5);
  RateLimits rates;
  rates.delta = VectorXd::Constant(p.nu + 1, 1.0);
  EXPECT_THROW(multiple_shooting_qp(p, rates), std::invalid_argument);
  rates.delta = VectorXd::Constant(p.nu, -1.0);
  EXPECT_THROW(multiple_shooting_qp(p, rates), std::invalid_argument);
  rates.delta = VectorXd::Constant(p.nu, 1.0);
  rates.u_previous = VectorXd::Zero(p.nu - 1);
  EXPECT_THROW(multiple_shooting_qp(p, rates), std::invalid_argument);
  rates.delta.resize(0);
  rates.u_previous = VectorXd::Zero(p.nu);
  EXPECT_THROW(multiple_shooting_qp(p, rates), std::invalid_argument);
}

// MultipleShootingSolver in an LPV iteration's loop (new vectors, warm starts, new rate-limit
// values) without allocation, solving as the Riccati solver does without rate rows and as a
// fresh setup does with them; A, B changed through Change::all as a fresh setup solves it.
TEST(MultipleShootingSolver, LoopOfVectorUpdatesSolvesWithoutAllocating) {
  std::mt19937_64 rng(10);
  StageQp p = test::qarm_stage_qp(rng, 30);
  MultipleShootingSolver plain;
  RiccatiSolver riccati;
  RateLimits rates;
  rates.delta = VectorXd::Constant(p.nu, 2.0);
  rates.u_previous = VectorXd::Zero(p.nu);
  MultipleShootingSolver limited(rates);
  plain.setup(p);
  riccati.setup(p);
  limited.setup(p);
  ASSERT_EQ(plain.solve(), Status::optimal);
  ASSERT_EQ(limited.solve(), Status::optimal);
  ActiveSet plain_warm = plain.solution().active, limited_warm = limited.solution().active;
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int it = 0; it < 3; ++it) {
    test::perturb_lpv_vectors(rng, n01, p, 1e-2, 0.3);
    rates.u_previous = limited.solution().u.head(p.nu);  // the input applied
    Status a = Status::not_set_up, b = Status::not_set_up, c = Status::not_set_up;
    {
      test::NoAllocationScope guard;
      plain.update(p, Change::vectors);
      a = plain.solve(plain_warm);
      limited.set_rate_limits(rates);
      limited.update(p, Change::vectors);
      b = limited.solve();
      c = limited.solve(limited_warm);
      plain_warm = plain.solution().active;
      limited_warm = limited.solution().active;
      EXPECT_EQ(guard.stop(), 0);
    }
    ASSERT_EQ(a, Status::optimal);
    ASSERT_EQ(b, Status::optimal);
    ASSERT_EQ(c, Status::optimal);
    riccati.update(p, Change::vectors);
    ASSERT_EQ(riccati.solve(), Status::optimal);
    const VectorXd& u = riccati.solution().u;
    EXPECT_LE(inf_norm(plain.solution().u - u), 1e-7 * (1.0 + inf_norm(u)));
    EXPECT_LE((plain.solution().x - riccati.solution().x).cwiseAbs().maxCoeff(),
              1e-7 * (1.0 + riccati.solution().x.cwiseAbs().maxCoeff()));
    MultipleShootingSolver fresh(rates);
    fresh.setup(p);
    ASSERT_EQ(fresh.solve(), Status::optimal);
    EXPECT_LE(inf_norm(limited.solution().u - fresh.solution().u),
              1e-9 * (1.0 + inf_norm(fresh.solution().u)));
  }
  for (Stage& s : p.stages) s.B *= 1.1;
  limited.update(p, Change::all);
  ASSERT_EQ(limited.solve(limited_warm), Status::optimal);
  MultipleShootingSolver fresh(rates);
  fresh.setup(p);
  ASSERT_EQ(fresh.solve(), Status::optimal);
  EXPECT_LE(inf_norm(limited.solution().u - fresh.solution().u),
            1e-9 * (1.0 + inf_norm(fresh.solution().u)));
  // Data of another horizon are refused as a status, and the next valid update is taken.
  const StageQp shorter = test::qarm_stage_qp(rng, 29);
  limited.update(shorter, Change::vectors);
  EXPECT_EQ(limited.solve(), Status::invalid_data);
  limited.update(p, Change::all);
  EXPECT_EQ(limited.solve(), Status::optimal);
}

// Soft rows go through SoftLifting as in the other stage solvers: the same inputs and slacks
// as RiccatiSolver.
TEST(MultipleShootingSolver, SoftRowsAsTheRiccatiSolver) {
  std::mt19937_64 rng(11);
  StageQp p = test::qarm_stage_qp(rng, 20);
  test::add_soft_joint_limits(p);
  RiccatiSolver riccati;
  MultipleShootingSolver solver;
  riccati.setup(p);
  solver.setup(p);
  ASSERT_EQ(riccati.solve(), Status::optimal);
  ASSERT_EQ(solver.solve(), Status::optimal);
  ASSERT_GT(riccati.solution().max_slack, 1e-3);
  EXPECT_LE(inf_norm(solver.solution().u - riccati.solution().u),
            1e-7 * (1.0 + inf_norm(riccati.solution().u)));
  EXPECT_LE(inf_norm(solver.solution().slack - riccati.solution().slack), 1e-7);
  EXPECT_NEAR(solver.solution().objective, riccati.solution().objective,
              1e-8 * (1.0 + std::abs(riccati.solution().objective)));
}

}  // namespace
}  // namespace gpmpc::qp

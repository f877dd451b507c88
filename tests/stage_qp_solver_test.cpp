// The contract of qp::StageQpSolver, checked on both bundled solvers by one typed test:
// CondensingSolver (condensing + dense dual active set) and RiccatiSolver (sparse dual active
// set on the stage form). Optimality is checked through the KKT conditions of the condensed
// problem built by the (independent) Condenser; warm-started and refactorising updates must
// not allocate; a problem the solver cannot take comes back as a status.

// Every Eigen heap allocation inside a guarded region must fail the test, in Release too.
// clang-format off
#include "support/eigen_no_malloc.hpp"  // must precede every Eigen include
// clang-format on

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "support/no_allocation_scope.hpp"
#include "support/qp_checks.hpp"
#include "support/random_qp.hpp"

namespace gpmpc::qp {
namespace {

using test::inf_norm;
using test::NoAllocationScope;

// The inner solver's multipliers, in the indexing of the condensed problem for both solvers.
const dense::Result& multipliers(const CondensingSolver& s) { return s.dense_solver().result(); }
const sparse::Result& multipliers(const RiccatiSolver& s) { return s.sparse_solver().result(); }

/// The solution satisfies the KKT conditions of `p` condensed by the Condenser, its states are
/// the simulation of its inputs and its objective is the stage-wise cost.
template <typename Solver>
::testing::AssertionResult solves_to_kkt(const StageQp& p, const Solver& solver, double tol) {
  const StageSolution& sol = solver.solution();
  MatrixXd X;
  simulate(p, sol.u, X);
  if ((X - sol.x).cwiseAbs().maxCoeff() > 1e-12 * (1.0 + X.cwiseAbs().maxCoeff()))
    return ::testing::AssertionFailure() << "states are not the simulation of the inputs";
  const double cost = stage_cost(p, sol.u, X);
  if (std::abs(sol.objective - cost) > 1e-9 * (1.0 + std::abs(cost)))
    return ::testing::AssertionFailure() << "objective " << sol.objective << " != cost " << cost;
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  return test::kkt_holds(d, sol.u, multipliers(solver).y_bounds, multipliers(solver).y_rows, tol);
}

/// The QArm problem with state bounds and a polytopic row on the states, as the LPV-MPC
/// tightening produces them.
StageQp qarm_with_state_rows(std::mt19937_64& rng) {
  StageQp p = test::qarm_stage_qp(rng);
  for (Index i = 1; i < p.horizon(); ++i) {
    Stage& s = p.stages[std::size_t(i)];
    s.x_upper[1] = 4.0;
    s.x_lower[1] = -4.0;
    s.D = MatrixXd::Zero(1, p.nx);
    s.D(0, 0) = 1.0;
    s.D(0, 2) = 1.0;
    s.E = MatrixXd::Zero(1, p.nu);
    s.lower = VectorXd::Constant(1, -2.0);
    s.upper = VectorXd::Constant(1, 2.0);
  }
  return p;
}

template <typename Solver>
class StageQpSolverContract : public ::testing::Test {};

using Solvers = ::testing::Types<CondensingSolver, RiccatiSolver>;
TYPED_TEST_SUITE(StageQpSolverContract, Solvers);

// An LPV iteration's loop: new vectors each time, warm-started from the previous active set.
TYPED_TEST(StageQpSolverContract, WarmStartedLoopSolvesToKktWithoutAllocating) {
  std::mt19937_64 rng(141);
  StageQp p = qarm_with_state_rows(rng);
  TypeParam concrete;
  StageQpSolver& solver = concrete;
  solver.setup(p);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const int cold_iterations = solver.solution().iterations;
  ActiveSet previous = solver.solution().active;
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int it = 0; it < 4; ++it) {
    test::perturb_lpv_vectors(rng, n01, p, 1e-2, 0.3);
    {
      NoAllocationScope guard;
      solver.update(p, Change::vectors);
      ASSERT_EQ(solver.solve(), Status::optimal);  // cold, in the same storage
      ASSERT_EQ(solver.solve(previous), Status::optimal);
      EXPECT_EQ(guard.stop(), 0);
    }
    const StageSolution& sol = solver.solution();
    EXPECT_LT(sol.iterations, cold_iterations);
    EXPECT_TRUE(solves_to_kkt(p, concrete, 1e-8));
    EXPECT_LE(sol.u.maxCoeff(), 10.0 + 1e-9);
    EXPECT_GE(sol.u.minCoeff(), -10.0 - 1e-9);
    previous = sol.active;
  }
  // A change of A, B goes through the full path and is solved as a fresh setup solves it.
  for (Stage& s : p.stages) s.B *= 1.1;
  solver.update(p, Change::all);
  ASSERT_EQ(solver.solve(previous), Status::optimal);
  TypeParam fresh;
  fresh.setup(p);
  ASSERT_EQ(fresh.solve(), Status::optimal);
  EXPECT_LE(inf_norm(fresh.solution().u - solver.solution().u), 1e-9);
}

// A(p) changing every LPV iteration (Van der Pol size): update(Change::all) works in the
// storage of setup, so the update and the warm solve do not allocate, and solve the new
// problem as a fresh setup does.
TYPED_TEST(StageQpSolverContract, TimeVaryingDynamicsUpdateAllDoesNotAllocate) {
  std::mt19937_64 rng(2027);
  std::normal_distribution<double> n01(0.0, 1.0);
  TypeParam solver;
  solver.setup(test::vanderpol_stage_qp(rng, n01));
  ASSERT_EQ(solver.solve(), Status::optimal);
  ActiveSet previous = solver.solution().active;
  for (int it = 0; it < 4; ++it) {
    const StageQp p = test::vanderpol_stage_qp(rng, n01);  // allocates: outside the guard
    {
      NoAllocationScope guard;
      solver.update(p, Change::all);
      ASSERT_EQ(solver.solve(previous), Status::optimal);
      EXPECT_EQ(guard.stop(), 0);
    }
    EXPECT_TRUE(solves_to_kkt(p, solver, 1e-8));
    TypeParam fresh;
    fresh.setup(p);
    ASSERT_EQ(fresh.solve(), Status::optimal);
    const VectorXd& u = fresh.solution().u;
    EXPECT_LE(inf_norm(solver.solution().u - u), 1e-9 * (1.0 + inf_norm(u)));
    previous = solver.solution().active;
  }
}

// A QP whose condensed Hessian is indefinite (a stage's R = −1000·I) is not_convex via setup()
// + solve() and via update(Change::all) + solve(); update(Change::vectors) and a warm start keep
// it so; the next definite update(Change::all) solves exactly as a fresh setup does. No
// allocation on that path.
TYPED_TEST(StageQpSolverContract, IndefiniteHessianIsNotConvexViaSetupAndUpdate) {
  std::mt19937_64 rng(143);
  const StageQp good = test::random_stage_qp(rng, 4, 2, 15);
  StageQp bad = good;
  bad.stages[7].R = -1e3 * MatrixXd::Identity(2, 2);
  {  // the independent check: the condensed H has a negative diagonal entry
    Condenser condenser;
    dense::Qp d;
    condenser.setup(bad, d);
    ASSERT_LT(d.H.diagonal().minCoeff(), 0.0);
  }
  TypeParam from_setup, fresh, solver;
  from_setup.setup(bad);
  EXPECT_EQ(from_setup.solve(), Status::not_convex);
  EXPECT_EQ(from_setup.solution().status, Status::not_convex);
  EXPECT_EQ(from_setup.solution().iterations, 0);
  fresh.setup(good);
  solver.setup(good);
  ASSERT_EQ(fresh.solve(), Status::optimal);
  ASSERT_EQ(solver.solve(), Status::optimal);
  Status via_update = Status::optimal, vectors_after = Status::optimal,
         warm_after = Status::optimal, recovered = Status::not_set_up;
  long n = 0;
  {
    NoAllocationScope guard;
    solver.update(bad, Change::all);
    via_update = solver.solve();
    solver.update(bad, Change::vectors);
    vectors_after = solver.solve();
    warm_after = solver.solve(fresh.solution().active);
    solver.update(good, Change::all);
    recovered = solver.solve();
    n = guard.stop();
  }
  EXPECT_EQ(n, 0);
  EXPECT_EQ(via_update, Status::not_convex);
  EXPECT_EQ(vectors_after, Status::not_convex);
  EXPECT_EQ(warm_after, Status::not_convex);
  EXPECT_EQ(recovered, Status::optimal);
  EXPECT_EQ(solver.solution().u, fresh.solution().u);
}

}  // namespace
}  // namespace gpmpc::qp

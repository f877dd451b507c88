// Tests of the qp/ layer: stage-structured problem, condensing, dense dual active-set solver,
// QP files. Optimality is checked through the KKT conditions, independently of the solver.

// Every Eigen heap allocation inside a guarded region must fail the test, in Release too.
// clang-format off
#include "support/eigen_no_malloc.hpp"  // must precede every Eigen include
// clang-format on

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <atomic>
#include <cmath>
#include <new>
#include <random>
#include <sstream>
#include <string>

#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/qp_file.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "support/no_allocation_scope.hpp"
#include "support/qp_checks.hpp"
#include "support/random_qp.hpp"

namespace gpmpc::qp {
namespace {

using test::KnownQpSettings;
using test::NoAllocationScope;
using test::random_known_qp;

using test::inf_norm;
using test::kkt_holds;

::testing::AssertionResult kkt_holds(const dense::Qp& qp, const dense::Result& r, double tol) {
  return kkt_holds(qp, r.x, r.y_bounds, r.y_rows, tol);
}

// ---- dense solver ----------------------------------------------------------------------------

TEST(DenseSolver, UnconstrainedEqualsMinusHinvF) {
  std::mt19937_64 rng(11);
  dense::Qp qp = dense::Qp::sized(30, 0);
  qp.H = test::random_spd(rng, 30, 0.1);
  qp.f = test::qp_normal_matrix(rng, 30, 1);
  dense::Solver solver(qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const VectorXd expected = -qp.H.llt().solve(qp.f);
  EXPECT_LE((solver.result().x - expected).norm(), 1e-12 * (1.0 + expected.norm()));
  EXPECT_EQ(solver.result().iterations, 1);
  EXPECT_EQ(solver.result().active.size(), 0);
  const VectorXd& x = solver.result().x;
  EXPECT_NEAR(solver.result().objective, 0.5 * x.dot(qp.H * x) + qp.f.dot(x), 1e-10);
}

struct KnownCase {
  Index n, m;
  KnownQpSettings options;
  const char* name;
};

class DenseKnown : public ::testing::TestWithParam<KnownCase> {};

TEST_P(DenseKnown, MatchesKnownSolutionAndKkt) {
  const KnownCase& c = GetParam();
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    std::mt19937_64 rng(1000 * seed + static_cast<std::uint64_t>(c.n + 7 * c.m));
    const test::KnownQp k = random_known_qp(rng, c.n, c.m, c.options);
    dense::Solver solver(k.qp);
    const Status status = solver.solve();
    ASSERT_EQ(status, Status::optimal) << c.name << " seed " << seed;
    const dense::Result& r = solver.result();
    EXPECT_TRUE(kkt_holds(k.qp, r, 1e-8)) << c.name << " seed " << seed;
    // The solution is unique (H ≻ 0), so it must be the one the QP was built around.
    EXPECT_LE(inf_norm(r.x - k.x), 1e-7 * (1.0 + inf_norm(k.x))) << c.name << " seed " << seed;
    EXPECT_TRUE(r.x.allFinite());
    // The built-in multipliers are a valid KKT certificate too (checks the checker).
    EXPECT_TRUE(kkt_holds(k.qp, k.x, k.y_bounds, k.y_rows, 1e-10));
  }
}

KnownQpSettings options_with(double pu, double pl, double pw, double pe, Index dup = 0) {
  KnownQpSettings o;
  o.p_upper = pu;
  o.p_lower = pl;
  o.p_weak = pw;
  o.p_equality = pe;
  o.duplicated_rows = dup;
  return o;
}

INSTANTIATE_TEST_SUITE_P(
    RandomQps, DenseKnown,
    ::testing::Values(KnownCase{5, 3, options_with(0.15, 0.15, 0.05, 0.05), "small"},
                      KnownCase{20, 10, options_with(0.15, 0.15, 0.05, 0.05), "medium"},
                      KnownCase{60, 80, options_with(0.15, 0.15, 0.05, 0.05), "more rows"},
                      KnownCase{200, 100, options_with(0.15, 0.15, 0.05, 0.05), "large"},
                      KnownCase{40, 40, options_with(0.35, 0.35, 0.0, 0.0), "many active"},
                      KnownCase{30, 60, options_with(0.3, 0.3, 0.2, 0.0), "more active than n"},
                      KnownCase{40, 30, options_with(0.1, 0.1, 0.3, 0.0), "weakly active"},
                      KnownCase{40, 30, options_with(0.05, 0.05, 0.0, 0.4), "equality rows"},
                      KnownCase{40, 40, options_with(0.2, 0.2, 0.1, 0.1, 15), "duplicated rows"},
                      KnownCase{10, 0, options_with(0.3, 0.3, 0.1, 0.1), "bounds only"}),
    [](const ::testing::TestParamInfo<KnownCase>& info) {
      std::string s = info.param.name;
      for (char& ch : s)
        if (ch == ' ') ch = '_';
      return s;
    });

TEST(DenseSolver, WarmStartFromOptimalActiveSetTakesOneIteration) {
  std::mt19937_64 rng(21);
  const test::KnownQp k = random_known_qp(rng, 50, 40, options_with(0.2, 0.2, 0.0, 0.05));
  dense::Solver solver(k.qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const dense::Result cold = solver.result();
  ASSERT_GT(cold.iterations, 5);
  ASSERT_EQ(solver.solve(cold.active), Status::optimal);
  const dense::Result& warm = solver.result();
  EXPECT_LE(warm.iterations, 2);
  EXPECT_LE(inf_norm(warm.x - cold.x), 1e-10 * (1.0 + inf_norm(cold.x)));
  EXPECT_TRUE(kkt_holds(k.qp, warm, 1e-8));
}

TEST(DenseSolver, WarmStartAfterPerturbationIsOptimalAndCheaper) {
  std::mt19937_64 rng(22);
  test::KnownQp k = random_known_qp(rng, 60, 40, options_with(0.25, 0.25, 0.0, 0.0));
  dense::Solver solver(k.qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const ActiveSet previous = solver.result().active;
  k.qp.f += 0.01 * test::qp_normal_matrix(rng, 60, 1);
  k.qp.upper.array() += 0.01;
  solver.update(k.qp, Change::vectors);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const dense::Result cold = solver.result();
  ASSERT_EQ(solver.solve(previous), Status::optimal);
  EXPECT_TRUE(kkt_holds(k.qp, solver.result(), 1e-8));
  EXPECT_LE(inf_norm(solver.result().x - cold.x), 1e-9 * (1.0 + inf_norm(cold.x)));
  EXPECT_LT(solver.result().iterations, cold.iterations);
}

TEST(DenseSolver, WarmStartWithWrongActiveSetStillOptimal) {
  std::mt19937_64 rng(23);
  const test::KnownQp k = random_known_qp(rng, 30, 30, options_with(0.2, 0.2, 0.05, 0.05, 5));
  dense::Solver solver(k.qp);
  ActiveSet wrong;
  wrong.bounds.assign(30, Side::upper);  // all bounds at their upper side: mostly wrong
  wrong.rows.assign(30, Side::lower);
  ASSERT_EQ(solver.solve(wrong), Status::optimal);
  EXPECT_TRUE(kkt_holds(k.qp, solver.result(), 1e-8));
  EXPECT_LE(inf_norm(solver.result().x - k.x), 1e-7 * (1.0 + inf_norm(k.x)));
}

TEST(DenseSolver, IllConditionedDegenerateProblemsDoNotCycle) {
  // cond(H) ~ 1e5 with weakly active constraints: a rounding-level violation of a
  // zero-multiplier constraint once made the solver add and drop it until the iteration limit.
  for (const std::uint64_t seed : {34u, 65u, 115u}) {
    std::mt19937_64 rng(seed * 31 + 5);
    const Index n = 5 + static_cast<Index>((seed * 7) % 120),
                m = static_cast<Index>((seed * 13) % 150);
    KnownQpSettings o;
    o.h_shift = 1e-4;
    const test::KnownQp k = random_known_qp(rng, n, m, o);
    dense::Solver solver(k.qp);
    ASSERT_EQ(solver.solve(), Status::optimal) << "seed " << seed;
    EXPECT_TRUE(kkt_holds(k.qp, solver.result(), 1e-8)) << "seed " << seed;
    EXPECT_LE(inf_norm(solver.result().x - k.x), 1e-7 * (1.0 + inf_norm(k.x)));
    ASSERT_EQ(solver.solve(solver.result().active), Status::optimal) << "seed " << seed;
    EXPECT_TRUE(kkt_holds(k.qp, solver.result(), 1e-8)) << "seed " << seed;
  }
}

TEST(DenseSolver, ContradictoryRowsAreInfeasible) {
  dense::Qp qp = dense::Qp::sized(1, 2);
  qp.A << 1.0, 1.0;
  qp.upper[0] = -1.0;  // x ≤ −1
  qp.lower[1] = 1.0;   // x ≥ 1
  dense::Solver solver(qp);
  EXPECT_EQ(solver.solve(), Status::infeasible);
  EXPECT_TRUE(solver.result().x.allFinite());
}

TEST(DenseSolver, RowAgainstBoundsIsInfeasible) {
  std::mt19937_64 rng(31);
  dense::Qp qp = dense::Qp::sized(5, 1);
  qp.H = test::random_spd(rng, 5, 0.1);
  qp.f = test::qp_normal_matrix(rng, 5, 1);
  qp.A.setOnes();
  qp.upper[0] = -1.0;  // Σx ≤ −1
  qp.lb.setZero();     // x ≥ 0
  dense::Solver solver(qp);
  EXPECT_EQ(solver.solve(), Status::infeasible);
  EXPECT_TRUE(solver.result().x.allFinite());
}

TEST(DenseSolver, LowerAboveUpperIsInfeasible) {
  dense::Qp qp = dense::Qp::sized(3, 1);
  qp.A << 1.0, 2.0, 3.0;
  qp.lower[0] = 1.0;
  qp.upper[0] = 0.0;
  dense::Solver solver(qp);
  EXPECT_EQ(solver.solve(), Status::infeasible);
  qp.lower[0] = -1.0;
  solver.update(qp, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::optimal);
  qp.lb[1] = 2.0;
  qp.ub[1] = 1.0;
  solver.update(qp, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::infeasible);
}

TEST(DenseSolver, IterationLimitIsReported) {
  std::mt19937_64 rng(41);
  const test::KnownQp k = random_known_qp(rng, 40, 40, options_with(0.3, 0.3, 0.0, 0.0));
  Settings s;
  s.max_iterations = 3;
  dense::Solver solver(k.qp, s);
  EXPECT_EQ(solver.solve(), Status::max_iterations);
  EXPECT_EQ(solver.result().iterations, 3);
  EXPECT_TRUE(solver.result().x.allFinite());
  s.max_iterations = 1000;
  solver.set_settings(s);
  EXPECT_EQ(solver.solve(), Status::optimal);
}

TEST(DenseSolver, RejectsBadProblems) {
  dense::Qp qp = dense::Qp::sized(2, 1);
  qp.H(0, 0) = -1.0;  // indefinite: a status of the solve, not a setup error
  dense::Solver indefinite(qp);
  EXPECT_EQ(indefinite.solve(), Status::not_convex);
  EXPECT_EQ(indefinite.result().status, Status::not_convex);
  qp = dense::Qp::sized(2, 1);
  qp.f[1] = std::nan("");
  try {
    dense::Solver solver(qp);
    FAIL() << "NaN in f accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("f"), std::string::npos) << e.what();
  }
  qp = dense::Qp::sized(2, 1);
  qp.lower.resize(3);
  EXPECT_THROW(dense::Solver{qp}, std::invalid_argument);
  dense::Solver unset;
  EXPECT_EQ(unset.solve(), Status::not_set_up);
}

// H with its smallest eigenvalue replaced by `lowest` (eigenvectors kept).
MatrixXd with_lowest_eigenvalue(const MatrixXd& h, double lowest) {
  Eigen::SelfAdjointEigenSolver<MatrixXd> eig(h);
  VectorXd lambda = eig.eigenvalues();
  lambda[0] = lowest;
  MatrixXd out = eig.eigenvectors() * lambda.asDiagonal() * eig.eigenvectors().transpose();
  return 0.5 * (out + out.transpose());
}

// A Hessian that is not positive definite is a status (not_convex) of the solve, whether it
// came with setup() or with update(Change::all); update(Change::vectors) keeps it; the next
// positive definite update(Change::all) solves as a fresh setup would. No allocation on that path.
TEST(DenseSolver, IndefiniteHessianIsNotConvexViaSetupAndUpdate) {
  std::mt19937_64 rng(77);
  const test::KnownQp k = random_known_qp(rng, 12, 8);
  for (double lowest : {-0.5, -1e-3}) {  // clearly and slightly indefinite
    dense::Qp bad = k.qp;
    bad.H = with_lowest_eigenvalue(k.qp.H, lowest);
    ASSERT_LT(Eigen::SelfAdjointEigenSolver<MatrixXd>(bad.H).eigenvalues()[0], 0.0);
    dense::Solver from_setup(bad);
    EXPECT_EQ(from_setup.solve(), Status::not_convex) << "lowest eigenvalue " << lowest;
    EXPECT_EQ(from_setup.result().iterations, 0);

    dense::Solver fresh(k.qp), solver(k.qp);
    ASSERT_EQ(fresh.solve(), Status::optimal);
    ASSERT_EQ(solver.solve(), Status::optimal);
    Status via_update = Status::optimal, vectors_after = Status::optimal,
           warm_after = Status::optimal, recovered = Status::not_set_up;
    const long n = test::allocations_during([&] {
      solver.update(bad, Change::all);
      via_update = solver.solve();
      solver.update(bad, Change::vectors);
      vectors_after = solver.solve();
      warm_after = solver.solve(fresh.result().active);
      solver.update(k.qp, Change::all);
      recovered = solver.solve();
    });
    EXPECT_EQ(n, 0);
    EXPECT_EQ(via_update, Status::not_convex);
    EXPECT_EQ(vectors_after, Status::not_convex);
    EXPECT_EQ(warm_after, Status::not_convex);
    EXPECT_EQ(recovered, Status::optimal);
    EXPECT_EQ(solver.result().x, fresh.result().x);
    EXPECT_LE(inf_norm(solver.result().x - k.x), 1e-7 * (1.0 + inf_norm(k.x)));
  }
}

// After setup, data that do not fit (sizes, NaN, an asymmetric H) and a warm start of the
// wrong sizes are a status (invalid_data) of the solve, not an exception; refused matrices
// stay refused until an update(Change::all) is taken, then the solver solves its data as
// before. No allocation on that path.
TEST(DenseSolver, InvalidUpdatesAreAStatusAndLeaveTheSolverUsable) {
  std::mt19937_64 rng(78);
  const test::KnownQp k = random_known_qp(rng, 10, 6);
  dense::Solver solver(k.qp);
  ASSERT_EQ(solver.solve(), Status::optimal);
  const VectorXd x = solver.result().x;
  dense::Qp nan_f = k.qp, asymmetric = k.qp, wrong_size = dense::Qp::sized(9, 6);
  nan_f.f[3] = std::nan("");
  asymmetric.H(0, 1) += 1.0;
  const ActiveSet wrong_warm{std::vector<Side>(3, Side::inactive), {}};
  std::vector<Status> statuses;
  statuses.reserve(8);
  const long n = test::allocations_during([&] {
    solver.update(nan_f, Change::vectors);
    statuses.push_back(solver.solve());
    solver.update(nan_f, Change::all);
    statuses.push_back(solver.solve());
    solver.update(asymmetric, Change::all);
    statuses.push_back(solver.solve());
    solver.update(wrong_size, Change::vectors);
    statuses.push_back(solver.solve());
    solver.update(k.qp, Change::vectors);  // the refused matrices stay refused
    statuses.push_back(solver.solve());
    solver.update(k.qp, Change::all);
    statuses.push_back(solver.solve(wrong_warm));
    statuses.push_back(solver.solve());
  });
  EXPECT_EQ(n, 0);
  const std::vector<Status> expected{
      Status::invalid_data, Status::invalid_data, Status::invalid_data, Status::invalid_data,
      Status::invalid_data, Status::invalid_data, Status::optimal};
  EXPECT_EQ(statuses, expected);
  EXPECT_EQ(solver.result().x, x);
}

TEST(DenseSolver, SolveDoesNotAllocate) {
  std::mt19937_64 rng(51);
  test::KnownQp k = random_known_qp(rng, 80, 60, options_with(0.2, 0.2, 0.05, 0.05, 5));
  dense::Solver solver(k.qp);
  ActiveSet previous;
  {
    NoAllocationScope guard;
    ASSERT_EQ(solver.solve(), Status::optimal);
    EXPECT_EQ(guard.stop(), 0);
  }
  previous = solver.result().active;
  k.qp.f += 0.01 * test::qp_normal_matrix(rng, 80, 1);
  {
    NoAllocationScope guard;
    solver.update(k.qp, Change::vectors);
    ASSERT_EQ(solver.solve(previous), Status::optimal);
    EXPECT_EQ(guard.stop(), 0);
  }
  // The guard itself works: an allocating call is counted.
  {
    NoAllocationScope guard;
    std::vector<int>* v = new std::vector<int>(3);
    EXPECT_GT(guard.stop(), 0);
    delete v;
  }
}

// ---- stage QP and condensing -----------------------------------------------------------------

TEST(StageQp, ValidationNamesStageAndField) {
  std::mt19937_64 rng(61);
  StageQp p = test::random_stage_qp(rng, 3, 2, 5);
  EXPECT_NO_THROW(p.validate());
  p.stages[3].B.resize(3, 3);
  try {
    p.validate();
    FAIL() << "bad B accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("stage 3: B is 3×3, expected 3×2"), std::string::npos)
        << e.what();
  }
  p = test::random_stage_qp(rng, 3, 2, 5);
  p.stages[2].c[1] = std::nan("");
  try {
    p.validate();
    FAIL() << "NaN accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("stage 2: c has a NaN"), std::string::npos) << e.what();
  }
  p = test::random_stage_qp(rng, 3, 2, 5);
  p.terminal.lower.resize(7);
  EXPECT_THROW(p.validate(), std::invalid_argument);
  p = test::random_stage_qp(rng, 3, 2, 5);
  p.stages[0].x_lower[0] = -1.0;
  EXPECT_THROW(p.validate(), std::invalid_argument);
}

TEST(Condensing, CostAndConstraintsMatchStagewiseSimulation) {
  std::mt19937_64 rng(71);
  for (int trial = 0; trial < 5; ++trial) {
    const Index nx = 2 + trial, nu = 1 + trial % 3, N = 4 + 3 * trial;
    const StageQp p = test::random_stage_qp(rng, nx, nu, N);
    Condenser condenser;
    dense::Qp d;
    condenser.setup(p, d);
    EXPECT_NO_THROW(d.validate());
    const VectorXd U = test::qp_normal_matrix(rng, N * nu, 1);
    MatrixXd X;
    simulate(p, U, X);
    const double J = stage_cost(p, U, X);
    const double Jc = 0.5 * U.dot(d.H * U) + d.f.dot(U) + d.constant;
    EXPECT_NEAR(Jc, J, 1e-10 * (1.0 + std::abs(J))) << "trial " << trial;
    const VectorXd AU = d.A * U;
    const MatrixXd& xbar = condenser.free_response();
    for (Index i = 0; i <= N; ++i) {
      const bool term = i == N;
      const MatrixXd& D = term ? p.terminal.D : p.stages[static_cast<std::size_t>(i)].D;
      const VectorXd& up = term ? p.terminal.upper : p.stages[static_cast<std::size_t>(i)].upper;
      VectorXd v = D * X.col(i);
      if (!term) v += p.stages[static_cast<std::size_t>(i)].E * U.segment(i * nu, nu);
      const Index r0 = condenser.polytope_row(i);
      for (Index k = 0; k < D.rows(); ++k) {
        // Condensed row + the bound shift it absorbed = stage-wise constraint value.
        EXPECT_NEAR(AU[r0 + k] + (up[k] - d.upper[r0 + k]), v[k], 1e-10 * (1.0 + std::abs(v[k])));
        EXPECT_NEAR(up[k] - d.upper[r0 + k], (D * xbar.col(i))[k], 1e-12 * (1 + std::abs(up[k])));
      }
    }
    ASSERT_GT(condenser.state_bound_count(), 0u);
    for (std::size_t t = 0; t < condenser.state_bound_count(); ++t) {
      const Index i = condenser.state_bound_stage(t), k = condenser.state_bound_component(t);
      const Index r = condenser.state_bound_row(t);
      EXPECT_NEAR(AU[r] + xbar(k, i), X(k, i), 1e-10 * (1.0 + std::abs(X(k, i))));
    }
    for (Index i = 0; i < N; ++i) {
      EXPECT_EQ(d.lb.segment(i * nu, nu), p.stages[static_cast<std::size_t>(i)].u_lower);
      EXPECT_EQ(d.ub.segment(i * nu, nu), p.stages[static_cast<std::size_t>(i)].u_upper);
    }
  }
}

TEST(Condensing, UnconstrainedSolutionEqualsRiccatiLqr) {
  std::mt19937_64 rng(81);
  const Index nx = 4, nu = 2, N = 20;
  StageQp p = StageQp::sized(nx, nu, N);
  // Spectral radius pinned at 1.05 (mildly unstable, like a real plant): a random A with
  // radius 1.5 makes cond(H) ~ 1e8 over 20 steps, and then neither reference is accurate.
  MatrixXd A = MatrixXd::Identity(nx, nx) + 0.2 * test::qp_normal_matrix(rng, nx, nx);
  A *= 1.05 / Eigen::EigenSolver<MatrixXd>(A).eigenvalues().cwiseAbs().maxCoeff();
  const MatrixXd B = test::qp_normal_matrix(rng, nx, nu);
  const MatrixXd Q = test::random_spd(rng, nx, 0.1), R = test::random_spd(rng, nu, 0.5);
  for (Stage& s : p.stages) {
    s.A = A;
    s.B = B;
    s.Q = Q;
    s.R = R;
  }
  p.terminal.Q = test::random_spd(rng, nx, 1.0);
  p.x0 = test::qp_normal_matrix(rng, nx, 1);
  // Backward Riccati recursion, then the closed-loop rollout u_i = −K_i x_i.
  std::vector<MatrixXd> K(static_cast<std::size_t>(N));
  MatrixXd P = p.terminal.Q;
  for (Index i = N - 1; i >= 0; --i) {
    const MatrixXd Ki = (R + B.transpose() * P * B).ldlt().solve(B.transpose() * P * A);
    P = Q + A.transpose() * P * (A - B * Ki);
    P = (0.5 * (P + P.transpose())).eval();
    K[static_cast<std::size_t>(i)] = Ki;
  }
  VectorXd U_lqr(N * nu), x = p.x0;
  for (Index i = 0; i < N; ++i) {
    U_lqr.segment(i * nu, nu) = -K[static_cast<std::size_t>(i)] * x;
    x = A * x + B * U_lqr.segment(i * nu, nu);
  }
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  dense::Solver solver(d);
  ASSERT_EQ(solver.solve(), Status::optimal);
  EXPECT_LE(inf_norm(solver.result().x - U_lqr), 1e-9 * (1.0 + inf_norm(U_lqr)));
  // The optimal cost is ½x₀ᵀP₀x₀.
  EXPECT_NEAR(solver.result().objective, 0.5 * p.x0.dot(P * p.x0), 1e-9 * p.x0.squaredNorm());
}

TEST(Condensing, VectorUpdateEqualsFullCondensing) {
  std::mt19937_64 rng(91);
  StageQp p = test::random_stage_qp(rng, 5, 2, 12);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  // Change only what LPV-EM changes: x0, c, linear costs, bounds.
  p.x0 = test::qp_normal_matrix(rng, 5, 1);
  for (Stage& s : p.stages) {
    s.c = test::qp_normal_matrix(rng, 5, 1);
    s.q = test::qp_normal_matrix(rng, 5, 1);
    s.r = test::qp_normal_matrix(rng, 2, 1);
    s.upper.array() += 0.1;
    s.u_lower.array() -= 0.05;
  }
  p.stages[4].x_lower[0] -= 0.2;
  {
    NoAllocationScope guard;
    condenser.update_vectors(p, d);
    EXPECT_EQ(guard.stop(), 0);
  }
  Condenser fresh;
  dense::Qp e;
  fresh.setup(p, e);
  EXPECT_EQ(d.H, e.H);
  EXPECT_EQ(d.A, e.A);
  EXPECT_LE(inf_norm(d.f - e.f), 1e-13 * (1.0 + inf_norm(e.f)));
  EXPECT_EQ(d.lb, e.lb);
  EXPECT_EQ(d.ub, e.ub);
  EXPECT_NEAR(d.constant, e.constant, 1e-12 * (1.0 + std::abs(e.constant)));
  for (Index r = 0; r < d.m(); ++r) {
    EXPECT_DOUBLE_EQ(d.lower[r], e.lower[r]);
    EXPECT_DOUBLE_EQ(d.upper[r], e.upper[r]);
  }
  // A state bound that appears after setup has no row: refused.
  p.stages[5].x_upper[2] = 1.0;
  EXPECT_FALSE(condenser.update_vectors(p, d));
  EXPECT_FALSE(condenser.update_matrices(p, d));
}

TEST(Condensing, RandomStageQpsSolveToKkt) {
  std::mt19937_64 rng(101);
  for (int trial = 0; trial < 6; ++trial) {
    test::RandomStageSettings o;
    o.tightness = trial % 2 == 0 ? 0.05 : 0.3;  // tight margins: many active constraints
    const StageQp p = test::random_stage_qp(rng, 4, 2, 10 + 5 * trial, o);
    Condenser condenser;
    dense::Qp d;
    condenser.setup(p, d);
    dense::Solver solver(d);
    ASSERT_EQ(solver.solve(), Status::optimal) << "trial " << trial;
    EXPECT_TRUE(kkt_holds(d, solver.result(), 1e-8)) << "trial " << trial;
    EXPECT_GT(solver.result().active.size(), 0);
  }
}

TEST(Condensing, InfeasibleStageProblemIsReported) {
  StageQp p = StageQp::sized(1, 1, 3);
  for (Stage& s : p.stages) {
    s.A(0, 0) = 1.0;
    s.B(0, 0) = 1.0;
    s.u_lower[0] = -1.0;
    s.u_upper[0] = 1.0;
  }
  p.terminal.x_lower[0] = 10.0;  // three steps of |u| ≤ 1 cannot reach x ≥ 10 from 0
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  dense::Solver solver(d);
  EXPECT_EQ(solver.solve(), Status::infeasible);
  p.terminal.x_lower[0] = 2.5;
  condenser.update_vectors(p, d);
  solver.update(d, Change::vectors);
  ASSERT_EQ(solver.solve(), Status::optimal);
  EXPECT_TRUE(kkt_holds(d, solver.result(), 1e-8));
}

TEST(Condensing, QarmWarmStartedLoopDoesNotAllocate) {
  std::mt19937_64 rng(111);
  StageQp p = test::qarm_stage_qp(rng);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  dense::Solver solver(d);
  ASSERT_EQ(solver.solve(), Status::optimal);
  EXPECT_GT(solver.result().active.size(), 4);
  EXPECT_TRUE(kkt_holds(d, solver.result(), 1e-8));
  ActiveSet previous = solver.result().active;
  std::normal_distribution<double> n01(0.0, 1.0);
  for (int it = 0; it < 5; ++it) {
    test::perturb_lpv_vectors(rng, n01, p, 1e-3, 0.2);
    {
      NoAllocationScope guard;
      condenser.update_vectors(p, d);
      solver.update(d, Change::vectors);
      ASSERT_EQ(solver.solve(previous), Status::optimal);
      EXPECT_EQ(guard.stop(), 0);
    }
    EXPECT_TRUE(kkt_holds(d, solver.result(), 1e-8));
    previous = solver.result().active;
  }
}

// ---- QP files --------------------------------------------------------------------------------

TEST(QpFile, DenseRoundTripIsByteIdenticalAndSolvesIdentically) {
  std::mt19937_64 rng(121);
  test::KnownQp k = random_known_qp(rng, 25, 20, options_with(0.2, 0.2, 0.05, 0.1, 3));
  k.qp.constant = 1.0 / 3.0;
  k.qp.H(0, 1) = k.qp.H(1, 0) = 1e-300;  // extreme exponents survive too
  const std::string text = to_text(k.qp);
  const dense::Qp back = dense_qp_from_text(text);
  EXPECT_EQ(to_text(back), text);
  EXPECT_EQ(back.H, k.qp.H);
  EXPECT_EQ(back.f, k.qp.f);
  EXPECT_EQ(back.A, k.qp.A);
  EXPECT_EQ(back.lower, k.qp.lower);  // ±inf compare equal
  EXPECT_EQ(back.upper, k.qp.upper);
  EXPECT_EQ(back.lb, k.qp.lb);
  EXPECT_EQ(back.ub, k.qp.ub);
  EXPECT_EQ(back.constant, k.qp.constant);
  dense::Solver a(k.qp), b(back);
  ASSERT_EQ(a.solve(), Status::optimal);
  ASSERT_EQ(b.solve(), Status::optimal);
  EXPECT_EQ(a.result().x, b.result().x);
  EXPECT_EQ(a.result().objective, b.result().objective);
}

TEST(QpFile, StageRoundTripThroughAFileIsByteIdentical) {
  std::mt19937_64 rng(131);
  StageQp p = test::random_stage_qp(rng, 3, 2, 6);
  p.stages[2].S.resize(0, 0);  // a stage without cross term
  const std::string path = ::testing::TempDir() + "gpmpc_qp_test_stage.qp";
  save_qp(p, path);
  const StageQp back = load_stage_qp(path);
  EXPECT_EQ(to_text(back), to_text(p));
  EXPECT_NO_THROW(back.validate());
  Condenser c1, c2;
  dense::Qp d1, d2;
  c1.setup(p, d1);
  c2.setup(back, d2);
  EXPECT_EQ(to_text(d1), to_text(d2));
  dense::Solver s1(d1), s2(d2);
  ASSERT_EQ(s1.solve(), Status::optimal);
  ASSERT_EQ(s2.solve(), Status::optimal);
  EXPECT_EQ(s1.result().x, s2.result().x);
  // The condensed QP through a file as well.
  const std::string dpath = ::testing::TempDir() + "gpmpc_qp_test_dense.qp";
  save_qp(d1, dpath);
  EXPECT_EQ(to_text(load_dense_qp(dpath)), to_text(d1));
  std::remove(path.c_str());
  std::remove(dpath.c_str());
}

// Soft weights are written for the stages that have them and read back: the solves of the
// read problem are bitwise those of the written one, with both solvers.
TEST(QpFile, SoftStageRoundTripSolvesIdentically) {
  std::mt19937_64 rng(132);
  const StageQp p =
      test::with_soft_rows(test::random_stage_qp(rng, 3, 2, 6), rng, 2, 1.5, 0.5, true);
  const StageQp back = stage_qp_from_text(to_text(p));
  EXPECT_EQ(to_text(back), to_text(p));
  EXPECT_EQ(back.stages[1].soft_linear, p.stages[1].soft_linear);
  EXPECT_EQ(back.terminal.soft_quadratic, p.terminal.soft_quadratic);
  EXPECT_EQ(back.stages[0].soft_linear.size(), 0);
  CondensingSolver a, b;
  a.setup(p);
  b.setup(back);
  ASSERT_EQ(a.solve(), Status::optimal);
  ASSERT_EQ(b.solve(), Status::optimal);
  EXPECT_EQ(a.solution().u, b.solution().u);
  EXPECT_EQ(a.solution().slack, b.solution().slack);
  EXPECT_GT(a.solution().max_slack, 0.4);  // the contradictory terminal rows
}

// Soft stage QPs through both stage solvers: updates (vectors and matrices) and warm solves
// do not allocate, and a changed soft-row pattern is refused as invalid data.
TEST(SoftRows, UpdatesAndWarmSolvesDoNotAllocate) {
  std::mt19937_64 rng(133);
  StageQp p = test::with_soft_rows(test::random_stage_qp(rng, 3, 2, 8), rng, 2, 1.0, 0.5, false);
  CondensingSolver dense;
  RiccatiSolver sparse;
  for (StageQpSolver* solver :
       {static_cast<StageQpSolver*>(&dense), static_cast<StageQpSolver*>(&sparse)}) {
    solver->setup(p);
    ASSERT_EQ(solver->solve(), Status::optimal);
    Status vectors = Status::not_set_up, all = Status::not_set_up;
    long n = 0;
    {
      NoAllocationScope scope;
      // Only the soft rows and the cost change: the hard rows keep the problem feasible.
      p.stages[3].upper[p.stages[3].upper.size() - 1] -= 0.02;
      p.stages[5].soft_linear[p.stages[5].soft_linear.size() - 1] *= 0.5;
      solver->update(p, Change::vectors);
      vectors = solver->solve(solver->solution().active);
      p.stages[2].Q(0, 0) += 0.01;
      p.stages[4].soft_quadratic[p.stages[4].soft_quadratic.size() - 1] *= 2;
      solver->update(p, Change::all);
      all = solver->solve(solver->solution().active);
      n = scope.stop();
    }
    EXPECT_EQ(n, 0);
    EXPECT_EQ(vectors, Status::optimal);
    EXPECT_EQ(all, Status::optimal);
    // A fresh setup on the updated data gives the same solution.
    CondensingSolver fresh;
    fresh.setup(p);
    ASSERT_EQ(fresh.solve(), Status::optimal);
    EXPECT_LT((fresh.solution().u - solver->solution().u).cwiseAbs().maxCoeff(), 1e-9);
    EXPECT_LT((fresh.solution().slack - solver->solution().slack).cwiseAbs().maxCoeff(), 1e-9);
    // Another soft-row pattern: refused.
    StageQp other = p;
    other.stages[2].soft_linear.setZero();
    other.stages[2].soft_quadratic.setZero();
    solver->update(other, Change::vectors);
    EXPECT_EQ(solver->solve(), Status::invalid_data);
  }
}

/// A dense QP with n0 coupled variables (random H, box [−1, 1], hard rows a·x ≤ upper that
/// x = 0 satisfies) and ns slack-like variables σ_t ≥ 0 (H_tt = ρ2 ∈ [0.5, 2], f_t = ρ1 ∈
/// [1, 5]: x_u violates every σ_t ≥ 0), each used by the row d_t·x − σ_t ≤ upper_t and, for
/// every other t, also by lower_t ≤ d_t·x + σ_t: the lifted form of soft rows.
dense::Qp soft_like_dense_qp(std::mt19937_64& rng, Index n0, Index hard, Index ns) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  Index m = hard;
  for (Index t = 0; t < ns; ++t) m += 1 + (t % 2);
  dense::Qp qp = dense::Qp::sized(n0 + ns, m);
  qp.H.topLeftCorner(n0, n0) = test::random_spd(rng, n0, 0.1);
  qp.f.head(n0) = 3.0 * test::qp_normal_matrix(rng, n0, 1);
  qp.lb.head(n0).setConstant(-1.0);
  qp.ub.head(n0).setConstant(1.0);
  qp.A.topLeftCorner(hard, n0) = test::qp_normal_matrix(rng, hard, n0);
  for (Index i = 0; i < hard; ++i) qp.upper[i] = 0.5 * u01(rng);
  Index r = hard;
  for (Index t = 0; t < ns; ++t) {
    const Index k = n0 + t;
    qp.H(k, k) = 0.5 + 1.5 * u01(rng);
    qp.f[k] = 1.0 + 4.0 * u01(rng);
    qp.lb[k] = 0.0;
    const MatrixXd d = test::qp_normal_matrix(rng, 1, n0);
    qp.A.block(r, 0, 1, n0) = d;
    qp.A(r, k) = -1.0;
    qp.upper[r++] = 0.3 * u01(rng) - 0.1;
    if (t % 2 == 0) continue;
    qp.A.block(r, 0, 1, n0) = d;
    qp.A(r, k) = 1.0;
    qp.lower[r++] = -0.3 * u01(rng) + 0.1;
  }
  return qp;
}

// Holding decoupled bounds outside the factor (Settings::implicit_decoupled_bounds) gives the
// plain dual method's solution and multipliers, in fewer active-set changes, cold and warm.
TEST(DenseSolver, ImplicitDecoupledBoundsGiveThePlainSolution) {
  for (std::uint64_t seed = 1; seed <= 10; ++seed) {
    std::mt19937_64 rng(700 + seed);
    const dense::Qp qp = soft_like_dense_qp(rng, 15, 8, 40);
    dense::Solver plain(qp);
    Settings with;
    with.implicit_decoupled_bounds = true;
    dense::Solver implicit(qp, with);
    ASSERT_EQ(plain.solve(), Status::optimal) << seed;
    ASSERT_EQ(implicit.solve(), Status::optimal) << seed;
    const dense::Result& p = plain.result();
    const dense::Result& r = implicit.result();
    EXPECT_TRUE(kkt_holds(qp, r, 1e-8)) << seed;
    const double scale = 1.0 + inf_norm(p.x);
    EXPECT_LE(inf_norm(r.x - p.x), 1e-9 * scale) << seed;
    EXPECT_LE(inf_norm(r.y_bounds - p.y_bounds), 1e-8 * (1.0 + inf_norm(p.y_bounds))) << seed;
    EXPECT_LE(inf_norm(r.y_rows - p.y_rows), 1e-8 * (1.0 + inf_norm(p.y_rows))) << seed;
    EXPECT_LT(r.iterations, p.iterations) << seed;
    // The held bounds are reported active: the result's active set is the plain one.
    EXPECT_EQ(r.active.bounds, p.active.bounds) << seed;
    EXPECT_EQ(r.active.rows, p.active.rows) << seed;
    // Warm starts from its own active set and from the plain solver's.
    const ActiveSet own = r.active;
    ASSERT_EQ(implicit.solve(own), Status::optimal) << seed;
    EXPECT_LE(implicit.result().iterations, 2) << seed;
    EXPECT_LE(inf_norm(implicit.result().x - p.x), 1e-9 * scale) << seed;
    ASSERT_EQ(implicit.solve(p.active), Status::optimal) << seed;
    EXPECT_LE(inf_norm(implicit.result().x - p.x), 1e-9 * scale) << seed;
    // From a wrong guess: every slack bound active, no row.
    ActiveSet guess = own;
    std::fill(guess.rows.begin(), guess.rows.end(), Side::inactive);
    ASSERT_EQ(implicit.solve(guess), Status::optimal) << seed;
    EXPECT_LE(inf_norm(implicit.result().x - p.x), 1e-9 * scale) << seed;
  }
}

/// The QArm problem (test::qarm_stage_qp) with soft joint limits |q_j| ≤ 0.5 rad
/// (test::add_soft_joint_limits()).
StageQp qarm_with_soft_joint_limits(std::mt19937_64& rng, Index N) {
  StageQp p = test::qarm_stage_qp(rng, N);
  test::add_soft_joint_limits(p);
  return p;
}

// A cold solve of a soft QP whose slacks are mostly 0 takes a few active-set changes per
// active row, not one per slack bound σ ≥ 0: both stage solvers hold the slack bounds outside
// the factor. The plain dual method on the same lifted problem (the condensed QP) agrees.
TEST(SoftRows, ColdSolveTakesFewerActiveSetChangesThanSlacks) {
  std::mt19937_64 rng(2024);
  const Index N = 30;
  const StageQp p = qarm_with_soft_joint_limits(rng, N);
  CondensingSolver dense;
  RiccatiSolver sparse;
  dense.setup(p);
  sparse.setup(p);
  ASSERT_EQ(dense.solve(), Status::optimal);
  ASSERT_EQ(sparse.solve(), Status::optimal);
  const Index slacks = dense.solution().slack.size();
  ASSERT_EQ(slacks, 8 * N);
  EXPECT_GT(dense.solution().max_slack, 0.05);  // some limits are violated
  EXPECT_LT(dense.solution().iterations, slacks / 4);
  EXPECT_LT(sparse.solution().iterations, slacks / 4);
  dense::Solver plain(dense.condensed());
  ASSERT_EQ(plain.solve(), Status::optimal);
  EXPECT_GT(plain.result().iterations, slacks);  // it adds the slack bounds one by one
  const VectorXd& x = plain.result().x;
  const Index nw = p.nu + 8;
  for (Index l = 0; l < N; ++l) {
    EXPECT_LE(inf_norm(dense.solution().u.segment(l * p.nu, p.nu) - x.segment(l * nw, p.nu)), 1e-8);
    EXPECT_LE(inf_norm(sparse.solution().u.segment(l * p.nu, p.nu) - x.segment(l * nw, p.nu)),
              1e-8);
  }
  EXPECT_LE(inf_norm(dense.solution().slack - sparse.solution().slack), 1e-8);
  // The active sets carry the held slack bounds: a warm start from them is immediate.
  EXPECT_EQ(dense.solution().active.bounds, plain.result().active.bounds);
  ASSERT_EQ(dense.solve(dense.solution().active), Status::optimal);
  ASSERT_EQ(sparse.solve(sparse.solution().active), Status::optimal);
  EXPECT_LE(dense.solution().iterations, 2);
  EXPECT_LE(sparse.solution().iterations, 2);
}

// Random soft stage QPs (one- and two-sided soft rows, and contradictory terminal rows that
// only the slacks reconcile): both stage solvers, cold and warm after a perturbation, give the
// plain dual method's solution of the same lifted problem (the condensed QP, solved with
// Settings::implicit_decoupled_bounds off).
TEST(SoftRows, StageSolversMatchThePlainDualMethod) {
  for (std::uint64_t seed = 1; seed <= 20; ++seed) {
    std::mt19937_64 rng(900 + seed);
    const bool conflicting = seed % 2 == 0;
    StageQp p = test::with_soft_rows(test::random_stage_qp(rng, 3, 2, 10), rng, 2,
                                     0.5 + 3.0 * double(seed % 5), 0.5, conflicting);
    CondensingSolver dense;
    RiccatiSolver sparse;
    dense.setup(p);
    sparse.setup(p);
    for (int round = 0; round < 2; ++round) {
      const Status ds = round == 0 ? dense.solve() : dense.solve(dense.solution().active);
      const Status ss = round == 0 ? sparse.solve() : sparse.solve(sparse.solution().active);
      dense::Solver plain(dense.condensed());
      ASSERT_EQ(plain.solve(), Status::optimal) << seed << " round " << round;
      ASSERT_EQ(ds, Status::optimal) << seed << " round " << round;
      ASSERT_EQ(ss, Status::optimal) << seed << " round " << round;
      const VectorXd& x = plain.result().x;
      const double scale = 1.0 + inf_norm(x);
      EXPECT_LE(inf_norm(dense.dense_solver().result().x - x), 1e-9 * scale) << seed;
      EXPECT_LE(inf_norm(sparse.solution().u - dense.solution().u), 1e-8 * scale) << seed;
      EXPECT_LE(inf_norm(sparse.solution().slack - dense.solution().slack), 1e-8 * scale) << seed;
      EXPECT_EQ(dense.dense_solver().result().active.bounds, plain.result().active.bounds) << seed;
      // The next round: shifted soft bounds and linear costs (the hard rows stay feasible).
      for (std::size_t i = 1; i < p.stages.size(); ++i) p.stages[i].upper.tail(1).array() -= 0.03;
      for (Stage& s : p.stages) s.q.array() += 0.2;
      dense.update(p, Change::vectors);
      sparse.update(p, Change::vectors);
    }
  }
}

/// Replaces the first occurrence of `from` in `text` by `to` (the test fails if absent).
std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

void expect_parse_error(const std::string& text, const std::string& message_part, bool stage) {
  try {
    if (stage) {
      stage_qp_from_text(text);
    } else {
      dense_qp_from_text(text);
    }
    ADD_FAILURE() << "accepted malformed file, expected error containing: " << message_part;
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find(message_part), std::string::npos) << e.what();
  }
}

TEST(QpFile, MalformedFilesThrowWithLineAndExpectation) {
  dense::Qp qp = dense::Qp::sized(2, 1);
  qp.A << 1.0, 2.0;
  qp.upper[0] = 3.0;
  const std::string good = to_text(qp);
  // Line 1 header, 2 comment, 3 n, 4 m, 5 constant, 6 "H 2 2", 7–8 rows, 9 "f 2", 10 values.
  EXPECT_NO_THROW(dense_qp_from_text(good));
  expect_parse_error(replaced(good, "gpmpc.qp/1 dense", "gpmpc.qp/2 dense"),
                     "line 1: expected 'gpmpc.qp/1 dense'", false);
  expect_parse_error(replaced(good, "H 2 2", "H 2 3"), "line 6: expected 'H 2 2', found 'H 2 3'",
                     false);
  expect_parse_error(replaced(good, "f 2\n0 0", "f 2\n0"),
                     "line 10: expected 2 numbers (f), found 1", false);
  expect_parse_error(replaced(good, "f 2\n0 0", "f 2\n0 x1"),
                     "line 10: expected a number (f), found 'x1'", false);
  expect_parse_error(replaced(good, "m 1", "m -1"), "line 4: expected 'm <non-negative integer>'",
                     false);
  expect_parse_error(good + "H 1 1\n", "expected end of file after 'end'", false);
  expect_parse_error(good.substr(0, good.find("\nlb ") + 1), "expected 'lb 2', found end of file",
                     false);
  expect_parse_error(to_text(StageQp::sized(1, 1, 1)), "line 1: expected 'gpmpc.qp/1 dense'",
                     false);
  // Comments and blank lines are allowed anywhere; numbers keep their line numbers.
  EXPECT_NO_THROW(dense_qp_from_text(replaced(good, "f 2\n", "\n# the linear cost\nf 2\n")));
  expect_parse_error(replaced(replaced(good, "f 2\n", "\n# c\nf 2\n"), "f 2\n0 0", "f 2\n0"),
                     "line 12: expected 2 numbers", false);

  const std::string stage = to_text(StageQp::sized(2, 1, 2));
  EXPECT_NO_THROW(stage_qp_from_text(stage));
  expect_parse_error(replaced(stage, "stage 1", "stage 7"), "expected 'stage 1', found 'stage 7'",
                     true);
  expect_parse_error(replaced(stage, "B 2 1", "B 1 2"), "expected 'B 2 1', found 'B 1 2'", true);
  expect_parse_error(replaced(stage, "terminal", "final"), "expected 'terminal', found 'final'",
                     true);
  expect_parse_error(replaced(stage, "E 0 1", "E 1 1\n5"), "expected 'E 0 1', found 'E 1 1'", true);
  // NaN is not a format error: a QP that broke a solver must stay readable.
  dense::Qp with_nan = qp;
  with_nan.f[0] = std::nan("");
  EXPECT_TRUE(std::isnan(dense_qp_from_text(to_text(with_nan)).f[0]));
  EXPECT_THROW(load_dense_qp("/nonexistent/dir/x.qp"), std::runtime_error);
}

}  // namespace
}  // namespace gpmpc::qp

// Tests of the sparse (Riccati-based) dual active-set solver on the stage form, qp/sparse/:
// agreement with the dense CondensingSolver, KKT conditions of the condensed problem checked
// independently, warm starts (also exchanged with the dense solver), infeasibility, iteration
// limit. The contract both stage solvers share (no allocation, not_convex) is in
// stage_qp_solver_test.cpp.

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <sstream>
#include <string>

#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "gpmpc/qp/stage_qp.hpp"
#include "support/qp_checks.hpp"
#include "support/random_qp.hpp"

namespace gpmpc::qp {
namespace {

using test::inf_norm;
using test::kkt_holds;

/// KKT of the sparse solution on the condensed problem built by the (independent) Condenser.
::testing::AssertionResult sparse_kkt_holds(const StageQp& p, const sparse::Result& r, double tol) {
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  const VectorXd U = Eigen::Map<const VectorXd>(r.u.data(), r.u.size());
  MatrixXd X;
  simulate(p, U, X);
  if ((X - r.x).cwiseAbs().maxCoeff() > 1e-9 * (1.0 + X.cwiseAbs().maxCoeff()))
    return ::testing::AssertionFailure() << "states are not the simulation of the inputs";
  return kkt_holds(d, U, r.y_bounds, r.y_rows, tol);
}

/// Duplicates polytopic row 0 of every stage onto row 1 (bounds and all): redundant rows.
void duplicate_rows(StageQp& p) {
  for (Stage& s : p.stages) {
    if (s.D.rows() < 2) continue;
    s.D.row(1) = s.D.row(0);
    s.E.row(1) = s.E.row(0);
    s.lower[1] = s.lower[0];
    s.upper[1] = s.upper[0];
  }
  if (p.terminal.D.rows() >= 2) {
    p.terminal.D.row(1) = p.terminal.D.row(0);
    p.terminal.lower[1] = p.terminal.lower[0];
    p.terminal.upper[1] = p.terminal.upper[0];
  }
}

/// Moves the bounds of inactive constraints onto the solution (x, u): they become weakly
/// active (active, multiplier 0) and the solution does not change. Every `every`-th one.
void make_weakly_active(StageQp& p, const MatrixXd& X, const MatrixXd& U, int every) {
  int count = 0;
  auto at = [&](double v, double& lo, double& up) {
    if (std::abs(v - lo) < 1e-6 || std::abs(v - up) < 1e-6) return;  // active already
    if (++count % every != 0) return;
    if (count % (2 * every) == 0)
      up = v;
    else
      lo = v;
  };
  for (Index i = 0; i < p.horizon(); ++i) {
    Stage& s = p.stages[static_cast<std::size_t>(i)];
    for (Index k = 0; k < p.nu; ++k) at(U(k, i), s.u_lower[k], s.u_upper[k]);
    const VectorXd v = s.D * X.col(i) + s.E * U.col(i);
    for (Index k = 0; k < s.D.rows(); ++k) at(v[k], s.lower[k], s.upper[k]);
  }
}

struct SparseCase {
  Index nx, nu, N;
  test::RandomStageSettings options;
  bool duplicated, weak;
  const char* name;
};

test::RandomStageSettings stage_options(Index nc, bool cross, bool state_bounds, double tight) {
  test::RandomStageSettings o;
  o.nc = nc;
  o.cross_term = cross;
  o.state_bounds = state_bounds;
  o.tightness = tight;
  return o;
}

class SparseAgrees : public ::testing::TestWithParam<SparseCase> {};

TEST_P(SparseAgrees, WithDenseSolverAndKkt) {
  const SparseCase& c = GetParam();
  for (std::uint64_t seed = 1; seed <= 5; ++seed) {
    std::mt19937_64 rng(7919 * seed + static_cast<std::uint64_t>(c.N + 13 * c.nx));
    StageQp p = test::random_stage_qp(rng, c.nx, c.nu, c.N, c.options);
    if (c.duplicated) duplicate_rows(p);
    if (c.weak) {
      sparse::Solver first(p);
      ASSERT_EQ(first.solve(), Status::optimal) << c.name << " seed " << seed;
      make_weakly_active(p, first.result().x, first.result().u, 3);
    }
    // Strongly unstable random dynamics over long horizons make problems with ~Np·nu active
    // constraints that take thousands of add/drop steps in either solver.
    Settings settings;
    settings.max_iterations = 20000;
    CondensingSolver dense;
    dense.setup(p, settings);
    ASSERT_EQ(dense.solve(), Status::optimal) << c.name << " seed " << seed;
    RiccatiSolver sparse;
    sparse.setup(p, settings);
    ASSERT_EQ(sparse.solve(), Status::optimal) << c.name << " seed " << seed;
    const StageSolution& s = sparse.solution();
    const StageSolution& d = dense.solution();
    const double scale = 1.0 + inf_norm(d.u);
    EXPECT_LE(inf_norm(s.u - d.u), 1e-8 * scale) << c.name << " seed " << seed;
    EXPECT_LE((s.x - d.x).cwiseAbs().maxCoeff(), 1e-8 * (1.0 + d.x.cwiseAbs().maxCoeff()))
        << c.name << " seed " << seed;
    EXPECT_NEAR(s.objective, d.objective, 1e-8 * (1.0 + std::abs(d.objective)))
        << c.name << " seed " << seed;
    EXPECT_TRUE(s.u.allFinite() && s.x.allFinite());
    EXPECT_TRUE(sparse_kkt_holds(p, sparse.sparse_solver().result(), 1e-8))
        << c.name << " seed " << seed;
    // The objective is the stage cost of the reported trajectory.
    const double J = stage_cost(p, s.u, s.x);
    EXPECT_NEAR(s.objective, J, 1e-10 * (1.0 + std::abs(J)));
    if (c.weak || c.options.tightness < 0.1) {
      EXPECT_GT(s.active.size(), c.N / 2) << c.name << " seed " << seed;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    RandomStageQps, SparseAgrees,
    ::testing::Values(
        SparseCase{3, 1, 4, stage_options(1, true, true, 0.3), false, false, "tiny"},
        SparseCase{4, 2, 10, stage_options(2, true, true, 0.3), false, false, "small"},
        SparseCase{6, 3, 30, stage_options(3, true, true, 0.3), false, false, "medium"},
        SparseCase{4, 2, 20, stage_options(0, false, false, 0.3), false, false,
                   "input bounds only"},
        SparseCase{4, 2, 20, stage_options(2, false, true, 0.02), false, false, "many active"},
        SparseCase{5, 2, 20, stage_options(3, true, true, 0.3), true, false, "duplicated rows"},
        SparseCase{5, 2, 20, stage_options(2, true, true, 0.3), false, true, "weakly active"},
        SparseCase{5, 2, 15, stage_options(3, true, true, 0.05), true, true, "degenerate tight"},
        SparseCase{4, 2, 80, stage_options(2, true, true, 0.2), false, false, "long horizon"}),
    [](const ::testing::TestParamInfo<SparseCase>& info) {
      std::string s = info.param.name;
      for (char& ch : s)
        if (ch == ' ') ch = '_';
      return s;
    });

TEST(SparseSolver, UnconstrainedEqualsCondensedMinusHinvF) {
  std::mt19937_64 rng(3);
  test::RandomStageSettings o = stage_options(0, true, false, 0.3);
  StageQp p = test::random_stage_qp(rng, 5, 2, 25, o);
  for (Stage& s : p.stages) {
    s.u_lower.setConstant(-infinity);
    s.u_upper.setConstant(infinity);
  }
  Condenser condenser;
  dense::Qp d;
  condenser.setup(p, d);
  const VectorXd expected = -d.H.llt().solve(d.f);
  sparse::Solver solver(p);
  ASSERT_EQ(solver.solve(), Status::optimal);
  EXPECT_EQ(solver.result().iterations, 1);
  const VectorXd U = Eigen::Map<const VectorXd>(solver.result().u.data(), 50);
  EXPECT_LE(inf_norm(U - expected), 1e-10 * (1.0 + inf_norm(expected)));
  const double J = 0.5 * expected.dot(d.H * expected) + d.f.dot(expected) + d.constant;
  EXPECT_NEAR(solver.result().objective, J, 1e-9 * (1.0 + std::abs(J)));
}

TEST(SparseSolver, QarmAgreesWithDenseAndManyBoundsAreActive) {
  for (const Index N : {Index{50}, Index{200}}) {
    std::mt19937_64 rng(111);
    const StageQp p = test::qarm_stage_qp(rng, N);
    CondensingSolver dense;
    dense.setup(p);
    ASSERT_EQ(dense.solve(), Status::optimal);
    RiccatiSolver sparse;
    sparse.setup(p);
    ASSERT_EQ(sparse.solve(), Status::optimal);
    EXPECT_GT(sparse.solution().active.size(), 4);
    EXPECT_LE(inf_norm(sparse.solution().u - dense.solution().u), 1e-8 * 11.0) << "N " << N;
    EXPECT_NEAR(sparse.solution().objective, dense.solution().objective,
                1e-8 * (1.0 + std::abs(dense.solution().objective)));
    EXPECT_TRUE(sparse_kkt_holds(p, sparse.sparse_solver().result(), 1e-8));
  }
}

TEST(SparseSolver, WarmStartFromOptimalActiveSetAndExchangeWithDense) {
  std::mt19937_64 rng(21);
  const StageQp p = test::random_stage_qp(rng, 5, 2, 30, stage_options(3, true, true, 0.05));
  RiccatiSolver sparse;
  sparse.setup(p);
  ASSERT_EQ(sparse.solve(), Status::optimal);
  const StageSolution cold = sparse.solution();
  ASSERT_GT(cold.iterations, 5);
  // Own active set.
  ASSERT_EQ(sparse.solve(cold.active), Status::optimal);
  EXPECT_LE(sparse.solution().iterations, 2);
  EXPECT_LE(inf_norm(sparse.solution().u - cold.u), 1e-10 * (1.0 + inf_norm(cold.u)));
  // Dense → sparse.
  CondensingSolver dense;
  dense.setup(p);
  ASSERT_EQ(dense.solve(), Status::optimal);
  ASSERT_EQ(sparse.solve(dense.solution().active), Status::optimal);
  EXPECT_LE(sparse.solution().iterations, 2);
  EXPECT_LE(inf_norm(sparse.solution().u - dense.solution().u), 1e-8 * (1.0 + inf_norm(cold.u)));
  // Sparse → dense.
  ASSERT_EQ(dense.solve(cold.active), Status::optimal);
  EXPECT_LE(dense.solution().iterations, 2);
  EXPECT_LE(inf_norm(dense.solution().u - cold.u), 1e-8 * (1.0 + inf_norm(cold.u)));
  // The active sets agree (nondegenerate problem).
  EXPECT_EQ(dense.solution().active.bounds, cold.active.bounds);
  EXPECT_EQ(dense.solution().active.rows, cold.active.rows);
}

TEST(SparseSolver, WarmStartWithWrongActiveSetStillOptimal) {
  std::mt19937_64 rng(23);
  StageQp p = test::random_stage_qp(rng, 4, 2, 20, stage_options(2, true, true, 0.1));
  duplicate_rows(p);
  sparse::Solver solver(p);
  ActiveSet wrong;
  wrong.bounds.assign(static_cast<std::size_t>(solver.constraints().bounds()), Side::upper);
  wrong.rows.assign(static_cast<std::size_t>(solver.constraints().rows()), Side::lower);
  ASSERT_EQ(solver.solve(wrong), Status::optimal);
  EXPECT_TRUE(sparse_kkt_holds(p, solver.result(), 1e-8));
  CondensingSolver dense;
  dense.setup(p);
  ASSERT_EQ(dense.solve(), Status::optimal);
  const VectorXd U = Eigen::Map<const VectorXd>(solver.result().u.data(), 40);
  EXPECT_LE(inf_norm(U - dense.solution().u), 1e-8 * (1.0 + inf_norm(U)));
}

TEST(SparseSolver, InfeasibleProblemsAreReported) {
  // Unreachable terminal bound.
  StageQp p = StageQp::sized(1, 1, 3);
  for (Stage& s : p.stages) {
    s.B(0, 0) = 1.0;
    s.u_lower[0] = -1.0;
    s.u_upper[0] = 1.0;
  }
  p.terminal.x_lower[0] = 10.0;
  RiccatiSolver solver;
  solver.setup(p);
  EXPECT_EQ(solver.solve(), Status::infeasible);
  EXPECT_TRUE(solver.solution().u.allFinite());
  p.terminal.x_lower[0] = 2.5;
  solver.update(p, Change::vectors);
  ASSERT_EQ(solver.solve(), Status::optimal);
  EXPECT_TRUE(sparse_kkt_holds(p, solver.sparse_solver().result(), 1e-8));
  // Contradictory polytopic rows at one stage: u ≤ −1 and u ≥ 1.
  StageQp c = StageQp::sized(2, 1, 4);
  for (Stage& s : c.stages) s.B << 0.0, 1.0;
  Stage& s1 = c.stages[1];
  s1.D = MatrixXd::Zero(2, 2);
  s1.E = MatrixXd::Ones(2, 1);
  s1.lower = Eigen::Vector2d(-infinity, 1.0);
  s1.upper = Eigen::Vector2d(-1.0, infinity);
  sparse::Solver contradictory(c);
  EXPECT_EQ(contradictory.solve(), Status::infeasible);
  EXPECT_TRUE(contradictory.result().u.allFinite());
  // A state bound against the input bounds: x₂[1] ≥ 5 with |u| ≤ 1 from 0.
  StageQp b = StageQp::sized(2, 1, 4);
  for (Stage& s : b.stages) {
    s.B << 0.0, 1.0;
    s.u_lower[0] = -1.0;
    s.u_upper[0] = 1.0;
  }
  b.stages[2].x_lower[1] = 5.0;
  sparse::Solver state(b);
  EXPECT_EQ(state.solve(), Status::infeasible);
  // lower > upper.
  b.stages[2].x_lower[1] = -infinity;
  b.stages[3].u_lower[0] = 2.0;
  state.update(b, Change::vectors);
  EXPECT_EQ(state.solve(), Status::infeasible);
  b.stages[3].u_lower[0] = -1.0;
  state.update(b, Change::vectors);
  EXPECT_EQ(state.solve(), Status::optimal);
}

TEST(SparseSolver, IterationLimitIsReported) {
  std::mt19937_64 rng(41);
  const StageQp p = test::random_stage_qp(rng, 4, 2, 20, stage_options(2, true, true, 0.02));
  Settings s;
  s.max_iterations = 3;
  sparse::Solver solver(p, s);
  EXPECT_EQ(solver.solve(), Status::max_iterations);
  EXPECT_EQ(solver.result().iterations, 3);
  EXPECT_TRUE(solver.result().u.allFinite());
  s.max_iterations = 1000;
  solver.set_settings(s);
  EXPECT_EQ(solver.solve(), Status::optimal);
}

TEST(SparseSolver, RejectsBadProblemsAndStructureChanges) {
  StageQp p = StageQp::sized(2, 1, 3);
  p.stages[1].R(0, 0) = -1.0;  // condensed Hessian indefinite: a status of the solve
  sparse::Solver indefinite(p);
  EXPECT_EQ(indefinite.solve(), Status::not_convex);
  p = StageQp::sized(2, 1, 3);
  p.stages[1].B.resize(2, 2);
  p.stages[1].B.setZero();
  try {
    sparse::Solver solver(p);
    FAIL() << "wrong B accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("stage 1"), std::string::npos) << e.what();
  }
  // After setup, data that do not fit are a status of the solve (invalid_data); the solver
  // keeps its data and takes the next valid update.
  p = StageQp::sized(2, 1, 3);
  sparse::Solver solver(p);
  ASSERT_EQ(solver.solve(), Status::optimal);
  p.stages[2].x_upper[0] = 1.0;  // a new finite state bound: no row for it
  solver.update(p, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  solver.update(p, Change::all);
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  p = StageQp::sized(2, 1, 3);
  p.stages[0].q[0] = std::nan("");
  solver.update(p, Change::vectors);
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  p.stages[0].q[0] = 0.0;
  p.stages[1].A(0, 1) = std::numeric_limits<double>::infinity();
  solver.update(p, Change::all);
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  EXPECT_EQ(solver.solve(ActiveSet{}), Status::invalid_data);  // warm start of wrong sizes
  solver.update(StageQp::sized(2, 1, 3), Change::vectors);     // refused matrices stay refused
  EXPECT_EQ(solver.solve(), Status::invalid_data);
  solver.update(StageQp::sized(2, 1, 3), Change::all);
  EXPECT_EQ(solver.solve(), Status::optimal);
  sparse::Solver unset;
  EXPECT_EQ(unset.solve(), Status::not_set_up);
}

}  // namespace
}  // namespace gpmpc::qp

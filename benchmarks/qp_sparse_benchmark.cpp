// Dense (condensing + dual active set) vs sparse (Riccati-based dual active set) vs multiple
// shooting (the CHOLMOD-based dual active set, when built with CHOLMOD), side by side through
// the StageQpSolver interface, on the QArm problem and the Van der Pol problem (A(p) changing
// every iteration), at Np = 50 and Np = 200 (Van der Pol also 1000); and QArm QPs with
// input-rate rows, which only the multiple-shooting form takes as stage rows (the dense solver
// takes them written in the inputs of the condensed problem).
// Run with --benchmark_repetitions=10 --benchmark_report_aggregates_only=true.
#include <benchmark/benchmark.h>

#include <stdexcept>
#include <string>
#include <type_traits>
#include <vector>

#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "qp_problems.hpp"
#ifdef GPMPC_WITH_CHOLMOD
#include "gpmpc/qp/cholmod/stage_solver.hpp"
#include "support/random_qp.hpp"
#endif

namespace {

using namespace gpmpc;
using namespace gpmpc::qp;
using bench::qarm_variants;
using bench::vanderpol_variants;

/// The timed loop of every benchmark here: update(what) with the next variant, then a solve,
/// warm-started from the previous solve's active set or cold. Counters: mean iterations and
/// mean size of the optimal active set.
template <class SolverT>
void update_and_solve(benchmark::State& state, const std::vector<StageQp>& variants, Change what,
                      bool warm, SolverT solver = SolverT()) {
  solver.setup(variants[0]);
  if (const Status s = solver.solve(); s != Status::optimal)
    throw std::runtime_error(std::string("benchmark QP not solved: ") + to_string(s) + " after " +
                             std::to_string(solver.solution().iterations) + " iterations");
  ActiveSet previous = solver.solution().active;
  std::size_t v = 0;
  long iterations = 0, active = 0, solves = 0;
  for (auto _ : state) {
    solver.update(variants[v], what);
    v = (v + 1) % variants.size();
    const Status status = warm ? solver.solve(previous) : solver.solve();
    if (status != Status::optimal) state.SkipWithError("not optimal");
    previous = solver.solution().active;  // same sizes: no allocation
    iterations += solver.solution().iterations;
    active += previous.size();
    ++solves;
    benchmark::DoNotOptimize(solver.solution().u.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
  state.counters["active"] = static_cast<double>(active) / static_cast<double>(solves);
}

/// QArm, update(Change::vectors) + warm-started solve: an LPV-EM iteration with constant A, B.
template <class SolverT>
void BM_QarmWarmStartedUpdateAndSolve(benchmark::State& state) {
  update_and_solve<SolverT>(state, qarm_variants(state.range(0), 16), Change::vectors, true);
}

/// QArm, update(Change::vectors) + cold solve.
template <class SolverT>
void BM_QarmColdUpdateAndSolve(benchmark::State& state) {
  update_and_solve<SolverT>(state, qarm_variants(state.range(0), 16), Change::vectors, false);
}

/// QArm, update(Change::all) (re-condensing + Gram matrix, or Riccati refactorisation) + warm
/// solve: what an LPV iteration costs when A(p), B(p) change.
template <class SolverT>
void BM_QarmFullUpdateAndSolve(benchmark::State& state) {
  update_and_solve<SolverT>(state, qarm_variants(state.range(0), 16), Change::all, true);
}

/// QArm with the soft joint limits (qarm_soft_variants: Np·8 slacks), update(Change::vectors)
/// + warm-started solve.
template <class SolverT>
void BM_QarmSoftWarmStartedUpdateAndSolve(benchmark::State& state) {
  update_and_solve<SolverT>(state, bench::qarm_soft_variants(state.range(0), 16), Change::vectors,
                            true);
}

/// QArm with the soft joint limits, update(Change::vectors) + cold solve: the first QP of an
/// LPV-MPC step.
template <class SolverT>
void BM_QarmSoftColdUpdateAndSolve(benchmark::State& state) {
  update_and_solve<SolverT>(state, bench::qarm_soft_variants(state.range(0), 16), Change::vectors,
                            false);
}

/// Van der Pol size (nx = 2, nu = 1) with A(p) changing every iteration: update(Change::all)
/// + warm solve, the LPV iteration of a nonlinear plant.
template <class SolverT>
void BM_VanDerPolFullUpdateAndSolve(benchmark::State& state) {
  update_and_solve<SolverT>(state, vanderpol_variants(state.range(0), 16), Change::all, true);
}

// Dense then sparse per benchmark, so the output reads as a side-by-side table.
BENCHMARK_TEMPLATE(BM_QarmWarmStartedUpdateAndSolve, CondensingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmWarmStartedUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmColdUpdateAndSolve, CondensingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmColdUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmFullUpdateAndSolve, CondensingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmFullUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmSoftWarmStartedUpdateAndSolve, CondensingSolver)
    ->Arg(50)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmSoftWarmStartedUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmSoftColdUpdateAndSolve, CondensingSolver)
    ->Arg(50)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmSoftColdUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_VanDerPolFullUpdateAndSolve, CondensingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Arg(1000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_VanDerPolFullUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Arg(200)
    ->Arg(1000)
    ->Unit(benchmark::kMicrosecond);

#ifdef GPMPC_WITH_CHOLMOD
// The multiple-shooting form on the same problems. QArm stops at Np = 200: the active set's
// Gram matrix and factor are (n + 1)² doubles each with n = Np·(nx + nu), 2.3 GB at Np = 1000.
BENCHMARK_TEMPLATE(BM_QarmWarmStartedUpdateAndSolve, MultipleShootingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmColdUpdateAndSolve, MultipleShootingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmFullUpdateAndSolve, MultipleShootingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_VanDerPolFullUpdateAndSolve, MultipleShootingSolver)
    ->Arg(50)
    ->Arg(200)
    ->Arg(1000)
    ->Unit(benchmark::kMicrosecond);

/// |u_{i+1} − u_i| ≤ 1.5 and |u₀ − 0| ≤ 1.5 on every input of the QArm problem: the first
/// inputs, which saturate at ±10 without them, ramp up instead.
RateLimits qarm_rate_limits() {
  RateLimits rates;
  rates.delta = VectorXd::Constant(4, 1.5);
  rates.u_previous = VectorXd::Zero(4);
  return rates;
}

/// QArm with rate rows, multiple shooting: update(Change::vectors) + warm or cold solve.
void BM_QarmRateLimitedMultipleShooting(benchmark::State& state) {
  update_and_solve(state, qarm_variants(state.range(0), 16), Change::vectors, state.range(1) != 0,
                   MultipleShootingSolver(qarm_rate_limits()));
}

/// The same QPs condensed, with the rate rows written in U, solved by dense::Solver:
/// update(Change::vectors) + warm or cold solve (the condensing of each variant is done before
/// the timed loop, so this leaves out the condensing of the vectors).
void BM_QarmRateLimitedCondensed(benchmark::State& state) {
  const std::vector<StageQp> variants = qarm_variants(state.range(0), 16);
  const RateLimits rates = qarm_rate_limits();
  std::vector<dense::Qp> condensed;
  for (const StageQp& p : variants) {
    Condenser condenser;
    dense::Qp d;
    condenser.setup(p, d);
    const Index nu = p.nu, N = p.horizon(), m = d.m(), extra = rate_rows(rates, N);
    d.A.conservativeResize(m + extra, Eigen::NoChange);
    d.A.bottomRows(extra).setZero();
    d.lower.conservativeResize(m + extra);
    d.upper.conservativeResize(m + extra);
    Index row = m;
    for (Index c = 0; c < nu; ++c) {
      d.A(row, c) = 1.0;
      d.lower[row] = rates.u_previous[c] - rates.delta[c];
      d.upper[row++] = rates.u_previous[c] + rates.delta[c];
      for (Index i = 0; i + 1 < N; ++i, ++row) {
        d.A(row, (i + 1) * nu + c) = 1.0;
        d.A(row, i * nu + c) = -1.0;
        d.lower[row] = -rates.delta[c];
        d.upper[row] = rates.delta[c];
      }
    }
    condensed.push_back(std::move(d));
  }
  const bool warm = state.range(1) != 0;
  dense::Solver solver(condensed[0]);
  if (solver.solve() != Status::optimal) throw std::runtime_error("benchmark QP not solved");
  ActiveSet previous = solver.result().active;
  std::size_t v = 0;
  long iterations = 0, active = 0, solves = 0;
  for (auto _ : state) {
    solver.update(condensed[v], Change::vectors);
    v = (v + 1) % condensed.size();
    const Status status = warm ? solver.solve(previous) : solver.solve();
    if (status != Status::optimal) state.SkipWithError("not optimal");
    previous = solver.result().active;
    iterations += solver.result().iterations;
    active += previous.size();
    ++solves;
    benchmark::DoNotOptimize(solver.result().x.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
  state.counters["active"] = static_cast<double>(active) / static_cast<double>(solves);
}

/// A general sparse QP without stage structure (test::random_known_sparse_qp: 4 entries per row
/// of A, H = BᵀB/3 + 0.1·I with 2 off-diagonal entries per column of B; m = n/2 rows, 2 % of the
/// bounds and rows active at each side, 1 % equalities): setup (factorisation) + cold solve,
/// dense::Solver on the same data as dense matrices against cholmod::Solver.
template <class SolverT>
void BM_RandomSparseQpSetupAndSolve(benchmark::State& state) {
  std::mt19937_64 rng(2026);
  test::KnownQpSettings o;
  o.p_upper = o.p_lower = 0.02;
  o.p_weak = 0.0;
  o.p_equality = 0.01;
  const Index n = state.range(0);
  const test::KnownSparseQp known = test::random_known_sparse_qp(rng, n, n / 2, 4, 2, o);
  const auto problem = [&] {
    if constexpr (std::is_same_v<SolverT, dense::Solver>)
      return known.qp.to_dense();
    else
      return known.qp;
  }();
  long iterations = 0, solves = 0;
  for (auto _ : state) {
    SolverT solver(problem);
    if (solver.solve() != Status::optimal) state.SkipWithError("not optimal");
    iterations += solver.result().iterations;
    ++solves;
    benchmark::DoNotOptimize(solver.result().x.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
}
BENCHMARK_TEMPLATE(BM_RandomSparseQpSetupAndSolve, dense::Solver)
    ->Arg(200)
    ->Arg(1000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_RandomSparseQpSetupAndSolve, cholmod::Solver)
    ->Arg(200)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMicrosecond);

// Args: Np, warm (1) or cold (0).
BENCHMARK(BM_QarmRateLimitedCondensed)
    ->Args({50, 1})
    ->Args({50, 0})
    ->Args({200, 1})
    ->Args({200, 0})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_QarmRateLimitedMultipleShooting)
    ->Args({50, 1})
    ->Args({50, 0})
    ->Args({200, 1})
    ->Args({200, 0})
    ->Unit(benchmark::kMicrosecond);
#endif

}  // namespace

// Dense (condensing + dual active set) vs sparse (Riccati-based dual active set), side by side
// through the StageQpSolver interface, on the QArm problem and the Van der Pol problem (A(p)
// changing every iteration), at Np = 50 and Np = 200.
// Run with --benchmark_repetitions=10 --benchmark_report_aggregates_only=true.
#include <benchmark/benchmark.h>

#include <stdexcept>
#include <vector>

#include "gpmpc/qp/dense/stage_solver.hpp"
#include "gpmpc/qp/sparse/stage_solver.hpp"
#include "qp_problems.hpp"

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
                      bool warm) {
  SolverT solver;
  solver.setup(variants[0]);
  if (solver.solve() != Status::optimal) throw std::runtime_error("benchmark QP not solved");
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
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_VanDerPolFullUpdateAndSolve, RiccatiSolver)
    ->Arg(50)
    ->Arg(200)
    ->Unit(benchmark::kMicrosecond);

}  // namespace

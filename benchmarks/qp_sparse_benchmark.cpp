// Dense (condensing + dual active set) vs sparse (Riccati-based dual active set) on the QArm
// problem, side by side through the StageQpSolver interface, at Np = 50 and Np = 200.
// Run with --benchmark_repetitions=10 --benchmark_report_aggregates_only=true.
#include <benchmark/benchmark.h>

#include <random>
#include <stdexcept>
#include <vector>

#include "gpmpc/qp/sparse/solver.hpp"
#include "gpmpc/qp/stage_solver.hpp"
#include "support/random_qp.hpp"

namespace {

using namespace gpmpc;
using namespace gpmpc::qp;

/// QArm variants as LPV-EM produces them between iterations (as in qp_benchmark.cpp): same
/// A, B, Q, R; perturbed affine terms c_i and tightened input bounds.
std::vector<StageQp> qarm_variants(Index N, int count) {
  std::mt19937_64 rng(2024);
  const StageQp base = test::qarm_stage_qp(rng, N);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<StageQp> out(static_cast<std::size_t>(count), base);
  for (StageQp& p : out) {
    for (Stage& s : p.stages) {
      for (Index k = 0; k < p.nx; ++k) s.c[k] = 2e-2 * n01(rng);
      const double tighten = 0.3 * std::abs(n01(rng));
      s.u_lower.setConstant(-10.0 + tighten);
      s.u_upper.setConstant(10.0 - tighten);
    }
  }
  return out;
}

/// update(Change::vectors) + warm-started solve from the previous active set.
template <class SolverT>
void BM_QarmWarmStartedUpdateAndSolve(benchmark::State& state) {
  const std::vector<StageQp> variants = qarm_variants(state.range(0), 16);
  SolverT solver;
  solver.setup(variants[0]);
  if (solver.solve() != Status::optimal) throw std::runtime_error("QArm QP not solved");
  ActiveSet previous = solver.solution().active;
  std::size_t v = 0;
  long iterations = 0, active = 0, solves = 0;
  for (auto _ : state) {
    solver.update(variants[v], Change::vectors);
    v = (v + 1) % variants.size();
    if (solver.solve(previous) != Status::optimal) state.SkipWithError("not optimal");
    previous = solver.solution().active;
    iterations += solver.solution().iterations;
    active += previous.size();
    ++solves;
    benchmark::DoNotOptimize(solver.solution().u.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
  state.counters["active"] = static_cast<double>(active) / static_cast<double>(solves);
}
BENCHMARK_TEMPLATE(BM_QarmWarmStartedUpdateAndSolve, CondensingSolver)
    ->Arg(50)->Arg(200)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmWarmStartedUpdateAndSolve, RiccatiSolver)
    ->Arg(50)->Arg(200)->Unit(benchmark::kMicrosecond);

/// update(Change::vectors) + cold solve.
template <class SolverT>
void BM_QarmColdUpdateAndSolve(benchmark::State& state) {
  const std::vector<StageQp> variants = qarm_variants(state.range(0), 16);
  SolverT solver;
  solver.setup(variants[0]);
  std::size_t v = 0;
  long iterations = 0, solves = 0;
  for (auto _ : state) {
    solver.update(variants[v], Change::vectors);
    v = (v + 1) % variants.size();
    if (solver.solve() != Status::optimal) state.SkipWithError("not optimal");
    iterations += solver.solution().iterations;
    ++solves;
    benchmark::DoNotOptimize(solver.solution().u.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
}
BENCHMARK_TEMPLATE(BM_QarmColdUpdateAndSolve, CondensingSolver)
    ->Arg(50)->Arg(200)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmColdUpdateAndSolve, RiccatiSolver)
    ->Arg(50)->Arg(200)->Unit(benchmark::kMicrosecond);

/// update(Change::all) (re-condensing + Gram matrix, or Riccati refactorisation) + warm solve:
/// what an LPV iteration costs when A(p), B(p) change.
template <class SolverT>
void BM_QarmFullUpdateAndSolve(benchmark::State& state) {
  const std::vector<StageQp> variants = qarm_variants(state.range(0), 16);
  SolverT solver;
  solver.setup(variants[0]);
  if (solver.solve() != Status::optimal) throw std::runtime_error("QArm QP not solved");
  ActiveSet previous = solver.solution().active;
  std::size_t v = 0;
  for (auto _ : state) {
    solver.update(variants[v], Change::all);
    v = (v + 1) % variants.size();
    if (solver.solve(previous) != Status::optimal) state.SkipWithError("not optimal");
    previous = solver.solution().active;
    benchmark::DoNotOptimize(solver.solution().u.data());
  }
}
BENCHMARK_TEMPLATE(BM_QarmFullUpdateAndSolve, CondensingSolver)
    ->Arg(50)->Arg(200)->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_QarmFullUpdateAndSolve, RiccatiSolver)
    ->Arg(50)->Arg(200)->Unit(benchmark::kMicrosecond);

}  // namespace

// Benchmarks of the qp/ layer: condensing and the dense dual active-set solver on MPC-sized
// problems. Run with --benchmark_repetitions=10 --benchmark_report_aggregates_only=true.
#include <benchmark/benchmark.h>

#include <stdexcept>
#include <vector>

#include "gpmpc/qp/condensing.hpp"
#include "gpmpc/qp/dense/solver.hpp"
#include "qp_problems.hpp"

namespace {

using namespace gpmpc;
using namespace gpmpc::qp;
using bench::qarm_variants;
using bench::vanderpol_variants;

/// Warm-started solve after a perturbation, the vector re-condensing counted in.
void BM_QarmWarmStartedUpdateAndSolve(benchmark::State& state) {
  const Index N = state.range(0);
  const std::vector<StageQp> variants = qarm_variants(N, 16);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(variants[0], d);
  dense::Solver solver(d);
  if (solver.solve() != Status::optimal) throw std::runtime_error("QArm QP not solved");
  ActiveSet previous = solver.result().active;
  std::size_t v = 0;
  long iterations = 0, active = 0, solves = 0;
  for (auto _ : state) {
    const StageQp& p = variants[v];
    v = (v + 1) % variants.size();
    condenser.update_vectors(p, d);
    solver.update(d, Change::vectors);
    const Status status = solver.solve(previous);
    if (status != Status::optimal) state.SkipWithError("not optimal");
    previous = solver.result().active;  // same sizes: vector assignment does not allocate
    iterations += solver.result().iterations;
    active += previous.size();
    ++solves;
    benchmark::DoNotOptimize(solver.result().x.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
  state.counters["active"] = static_cast<double>(active) / static_cast<double>(solves);
}
BENCHMARK(BM_QarmWarmStartedUpdateAndSolve)->Arg(50)->Unit(benchmark::kMicrosecond);

/// The same problems solved cold (empty initial active set), for comparison.
void BM_QarmColdUpdateAndSolve(benchmark::State& state) {
  const Index N = state.range(0);
  const std::vector<StageQp> variants = qarm_variants(N, 16);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(variants[0], d);
  dense::Solver solver(d);
  std::size_t v = 0;
  long iterations = 0, solves = 0;
  for (auto _ : state) {
    condenser.update_vectors(variants[v], d);
    v = (v + 1) % variants.size();
    solver.update(d, Change::vectors);
    if (solver.solve() != Status::optimal) state.SkipWithError("not optimal");
    iterations += solver.result().iterations;
    ++solves;
    benchmark::DoNotOptimize(solver.result().x.data());
  }
  state.counters["iters"] = static_cast<double>(iterations) / static_cast<double>(solves);
}
BENCHMARK(BM_QarmColdUpdateAndSolve)->Arg(50)->Unit(benchmark::kMicrosecond);

/// Vector-only re-condensing alone (x̄, costate, bounds).
void BM_QarmCondenseVectors(benchmark::State& state) {
  const std::vector<StageQp> variants = qarm_variants(state.range(0), 16);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(variants[0], d);
  std::size_t v = 0;
  for (auto _ : state) {
    condenser.update_vectors(variants[v], d);
    v = (v + 1) % variants.size();
    benchmark::DoNotOptimize(d.f.data());
  }
}
BENCHMARK(BM_QarmCondenseVectors)->Arg(50)->Unit(benchmark::kMicrosecond);

/// Structural work, once per (A, B, Q, R): H and A by the O(Np²) recursion, then the solver
/// setup (Cholesky of H and the Gram matrix).
void BM_QarmCondenseMatricesAndSetup(benchmark::State& state) {
  const std::vector<StageQp> variants = qarm_variants(state.range(0), 1);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(variants[0], d);
  dense::Solver solver;
  for (auto _ : state) {
    condenser.update_matrices(variants[0], d);
    solver.setup(d);
    benchmark::DoNotOptimize(d.H.data());
  }
}
BENCHMARK(BM_QarmCondenseMatricesAndSetup)->Arg(50)->Unit(benchmark::kMicrosecond);

/// Van der Pol size (nx = 2, nu = 1, Np = 50) with A(p) changing every iteration: full
/// re-condensing, solver setup and a warm-started solve.
void BM_VanDerPolFullUpdateAndSolve(benchmark::State& state) {
  const std::vector<StageQp> variants = vanderpol_variants(state.range(0), 16);
  Condenser condenser;
  dense::Qp d;
  condenser.setup(variants[0], d);
  dense::Solver solver(d);
  solver.solve();
  ActiveSet previous = solver.result().active;
  std::size_t v = 0;
  for (auto _ : state) {
    condenser.update_matrices(variants[v], d);
    v = (v + 1) % variants.size();
    solver.setup(d);
    if (solver.solve(previous) != Status::optimal) state.SkipWithError("not optimal");
    previous = solver.result().active;
    benchmark::DoNotOptimize(solver.result().x.data());
  }
}
BENCHMARK(BM_VanDerPolFullUpdateAndSolve)->Arg(50)->Unit(benchmark::kMicrosecond);

}  // namespace

// Moments of a QArm-sized GP at an uncertain input (method.md §3): 3 outputs, D = 10,
// dictionaries of 200/30/100 points (Sec. 5.1.3), a random full-rank Σw.
// Run: moments_benchmark --benchmark_repetitions=10 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <random>

#include "gpmpc/moments/evaluator.hpp"
#include "support/random_models.hpp"

namespace {

using namespace gpmpc;

struct QarmSizedProblem {
  GpModel model;
  VectorXd mean;
  MatrixXd cov;
};

const QarmSizedProblem& problem() {
  static const QarmSizedProblem p = [] {
    std::mt19937_64 rng(2023);
    QarmSizedProblem q;
    q.model = test::random_gp_model(rng, 10, {200, 30, 100});
    q.mean = test::random_vector(rng, 10, 1.0);
    q.cov = test::random_covariance(rng, 10, 10, 0.3);  // full rank, std ~ 0.3 per input
    return q;
  }();
  return p;
}

void run(benchmark::State& state, MomentMethod method) {
  const QarmSizedProblem& p = problem();
  MomentEvaluator ev(p.model);
  Moments out = ev.make_result();
  for (auto _ : state) {
    const MomentStatus s = ev.evaluate(method, p.mean, p.cov, out);
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(out.cov.data());
    benchmark::ClobberMemory();
  }
  if (ev.evaluate(method, p.mean, p.cov, out) != MomentStatus::success)
    state.SkipWithError("evaluation failed");
}

/// Exact moments, eq. (10a)–(10h).
void BM_ExactMoments(benchmark::State& state) { run(state, MomentMethod::exact); }
/// First-order Taylor moments, eq. (9).
void BM_TaylorMoments(benchmark::State& state) { run(state, MomentMethod::taylor); }
/// Mean equivalence: posterior mean and variance at μw.
void BM_MeanEquivalentMoments(benchmark::State& state) { run(state, MomentMethod::mean_equivalent); }

BENCHMARK(BM_ExactMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TaylorMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MeanEquivalentMoments)->Unit(benchmark::kMicrosecond);

}  // namespace

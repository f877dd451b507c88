// Moments of a GP at an uncertain input (method.md §3), at the examples' sizes: QArm-sized,
// 3 outputs, D = 10, dictionaries of 200/30/100 points (Sec. 5.1.3), a random full-rank Σw;
// Van der Pol-sized, 1 output, D = 1, 30 points (Sec. 5.2), as in every stage of LPV-EM.
// Run: moments_benchmark --benchmark_repetitions=10 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <random>

#include "gpmpc/moments/evaluator.hpp"
#include "support/random_models.hpp"

namespace {

using namespace gpmpc;

struct Problem {
  GpModel model;
  VectorXd mean;
  MatrixXd cov;
};

const Problem& qarm_sized() {
  static const Problem p = [] {
    std::mt19937_64 rng(2023);
    Problem q;
    q.model = test::random_gp_model(rng, 10, {200, 30, 100});
    q.mean = test::random_vector(rng, 10, 1.0);
    q.cov = test::random_covariance(rng, 10, 10, 0.3);  // full rank, std ~ 0.3 per input
    return q;
  }();
  return p;
}

const Problem& vanderpol_sized() {
  static const Problem p = [] {
    std::mt19937_64 rng(2024);
    Problem q;
    q.model = test::random_gp_model(rng, 1, {30});
    q.mean = test::random_vector(rng, 1, 1.0);
    q.cov = test::random_covariance(rng, 1, 1, 0.1);
    return q;
  }();
  return p;
}

void run(benchmark::State& state, const Problem& p, MomentMethod method) {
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
void BM_ExactMoments(benchmark::State& state) { run(state, qarm_sized(), MomentMethod::exact); }
/// First-order Taylor moments, eq. (9).
void BM_TaylorMoments(benchmark::State& state) { run(state, qarm_sized(), MomentMethod::taylor); }
/// Mean equivalence: posterior mean and variance at μw.
void BM_MeanEquivalentMoments(benchmark::State& state) {
  run(state, qarm_sized(), MomentMethod::mean_equivalent);
}
/// Exact moments of the Van der Pol-sized GP.
void BM_ExactMomentsVanderpolSized(benchmark::State& state) {
  run(state, vanderpol_sized(), MomentMethod::exact);
}

BENCHMARK(BM_ExactMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TaylorMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MeanEquivalentMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ExactMomentsVanderpolSized)->Unit(benchmark::kMicrosecond);

}  // namespace

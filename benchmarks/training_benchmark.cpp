// Training time of one GP output against the number of points N and the input dimension D.
//
//   build/release/benchmarks/training_benchmark --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <random>

#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/training.hpp"

namespace {

struct Data {
  gpmpc::RowMatrixX<double> x;
  gpmpc::VectorXd y;
};

// A smooth 10-D function with unequal relevance per input, plus noise of std 0.1.
Data make_data(gpmpc::Index n, gpmpc::Index d, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(-2, 2);
  std::normal_distribution<double> normal;
  Data data{gpmpc::RowMatrixX<double>(n, d), gpmpc::VectorXd(n)};
  for (gpmpc::Index i = 0; i < n; ++i) {
    double f = 0;
    for (gpmpc::Index k = 0; k < d; ++k) {
      data.x(i, k) = uniform(rng);
      f += std::sin(data.x(i, k) * double(k + 1) / double(d)) / double(k + 1);
    }
    data.y[i] = f + 0.1 * normal(rng);
  }
  return data;
}

void BM_TrainHyperparameters(benchmark::State& state) {
  const Data data = make_data(state.range(0), state.range(1), 42);
  gpmpc::TrainingResult result;
  for (auto _ : state) {
    result = gpmpc::train_hyperparameters(data.x, data.y);
    benchmark::DoNotOptimize(result.log_marginal_likelihood);
  }
  state.counters["evaluations"] = result.evaluations;
  state.counters["noise_std"] = result.hyperparameters.noise_std;
}
BENCHMARK(BM_TrainHyperparameters)
    ->Args({2000, 10})
    ->Args({500, 10})
    ->Iterations(1)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

void BM_SelectDictionary(benchmark::State& state) {
  const Data data = make_data(state.range(0), 10, 43);
  const gpmpc::SeArdHyperparameters hyper{0.5, gpmpc::VectorXd::Constant(10, 1.5), 0.1};
  gpmpc::DictionarySettings options;
  options.max_size = state.range(1);
  options.variance_threshold = 0;
  options.reference_size = 1;  // the greedy steps alone; the reference is one O(r³) solve
  for (auto _ : state)
    benchmark::DoNotOptimize(gpmpc::select_dictionary(data.x, data.y, hyper, options));
}
BENCHMARK(BM_SelectDictionary)->Args({5000, 200})->Unit(benchmark::kMillisecond);

}  // namespace

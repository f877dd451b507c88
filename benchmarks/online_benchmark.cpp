// Time of one online dictionary update (OnlineGpOutput::add, remove) against the dictionary
// size m, D = 4. Only the update itself is timed; the opposite update that restores the size
// runs outside the clock.
//
//   build/release/benchmarks/online_benchmark --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <chrono>
#include <random>

#include "gpmpc/gp/online.hpp"
#include "support/random_models.hpp"

namespace {

constexpr gpmpc::Index input_dim = 4;

double seconds_of(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Adds a point to a dictionary of m − 1 points (then removes a random one, untimed).
void BM_OnlineAdd(benchmark::State& state) {
  const gpmpc::Index m = state.range(0);
  std::mt19937_64 rng(1);
  gpmpc::OnlineSettings settings;
  settings.capacity = m;
  gpmpc::OnlineGpOutput gp(gpmpc::test::random_gp_output(rng, input_dim, m - 1), settings);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (auto _ : state) {
    const gpmpc::VectorXd w = gpmpc::test::random_vector(rng, input_dim, 1.5);
    const auto start = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(gp.add(w, u01(rng)));
    state.SetIterationTime(seconds_of(start));
    gp.remove(static_cast<gpmpc::Index>(u01(rng) * static_cast<double>(m)));
  }
}
BENCHMARK(BM_OnlineAdd)
    ->Arg(50)
    ->Arg(100)
    ->Arg(200)
    ->Arg(400)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

// Removes a random point of a dictionary of m points (then adds one, untimed).
void BM_OnlineRemove(benchmark::State& state) {
  const gpmpc::Index m = state.range(0);
  std::mt19937_64 rng(2);
  gpmpc::OnlineSettings settings;
  settings.capacity = m;
  gpmpc::OnlineGpOutput gp(gpmpc::test::random_gp_output(rng, input_dim, m), settings);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (auto _ : state) {
    const auto index = static_cast<gpmpc::Index>(u01(rng) * static_cast<double>(m));
    const auto start = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(gp.remove(index));
    state.SetIterationTime(seconds_of(start));
    gp.add(gpmpc::test::random_vector(rng, input_dim, 1.5), u01(rng));
  }
}
BENCHMARK(BM_OnlineRemove)
    ->Arg(50)
    ->Arg(100)
    ->Arg(200)
    ->Arg(400)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace

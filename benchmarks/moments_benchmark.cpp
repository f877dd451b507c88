// Moments of a GP at an uncertain input (method.md §3), at the examples' sizes: QArm-sized,
// 3 outputs, D = 10, dictionaries of 200/30/100 points (Sec. 5.1.3), a random full-rank Σw;
// Van der Pol-sized, 1 output, D = 1, 30 points (Sec. 5.2), as in every stage of LPV-EM.
// BM_ExactMomentsFloor sets one QArm-sized evaluation beside its floor on this CPU
// (docs/performance.md, "The floor of the exact moments"); BM_ExactMomentsThreads one on a
// ThreadPool beside the single-threaded evaluator (docs/performance.md, "Threads").
// Run: moments_benchmark --benchmark_repetitions=10 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/parallel/thread_pool.hpp"
#include "moments_floor.hpp"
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

void run(benchmark::State& state, const Problem& p, MomentMethod method,
         SimdPath path = widest_simd_path()) {
  if (!simd_path_supported(path)) {
    state.SkipWithError("this CPU does not run this SimdPath");
    return;
  }
  MomentEvaluator ev(p.model);
  ev.set_simd_path(path);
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
/// The same on one SimdPath of the kernels.
void BM_ExactMomentsPath(benchmark::State& state, SimdPath path) {
  run(state, qarm_sized(), MomentMethod::exact, path);
}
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

// Wall-clock time: ~40 ns a reading here, where the thread's CPU time costs ~1.4 µs (a system
// call in this VM), too much beside a 20 µs part; and a threaded evaluation's CPU time would
// count the caller's thread only.
double now_seconds() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

/// The time a cache line takes to go from this thread to another and back (ns, the median of
/// 9 runs of 20 000 round trips): what each exchange between two threads costs on this
/// machine. On a VM it depends on where the two vCPUs run, and it changes while the VM runs.
double round_trip_ns() {
  alignas(64) std::atomic<int> turn{0};
  constexpr int trips = 20000;
  std::vector<double> runs;
  for (int run = 0; run < 9; ++run) {
    std::thread other([&] {
      for (int k = 0; k < trips; ++k) {
        while (turn.load(std::memory_order_acquire) != 1) {
        }
        turn.store(0, std::memory_order_release);
      }
    });
    const double t0 = now_seconds();
    for (int k = 0; k < trips; ++k) {
      turn.store(1, std::memory_order_release);
      while (turn.load(std::memory_order_acquire) != 0) {
      }
    }
    runs.push_back((now_seconds() - t0) / trips * 1e9);
    other.join();
  }
  std::nth_element(runs.begin(), runs.begin() + 4, runs.end());
  return runs[4];
}

/// Exact moments on a ThreadPool of `threads` (the reported, manual time), with the
/// single-threaded evaluator timed in the same loop so that both see the same load:
/// speed_up = single / threaded from the mean times, speed_up_best from the fastest
/// iterations (less sensitive to preemption on a shared machine). The results are compared
/// with == once: the pool must change no bit.
void BM_ExactMomentsThreads(benchmark::State& state, const Problem& (*problem)(), int threads) {
  const Problem& p = problem();
  MomentEvaluator single(p.model), threaded(p.model);
  threaded.set_thread_pool(std::make_shared<ThreadPool>(threads));
  Moments a = single.make_result(), b = threaded.make_result();
  double t_single = 0, t_threaded = 0, best_single = 1e30, best_threaded = 1e30;
  for (auto _ : state) {
    const double t0 = now_seconds();
    benchmark::DoNotOptimize(single.evaluate(MomentMethod::exact, p.mean, p.cov, a));
    benchmark::ClobberMemory();
    const double t1 = now_seconds();
    benchmark::DoNotOptimize(threaded.evaluate(MomentMethod::exact, p.mean, p.cov, b));
    benchmark::ClobberMemory();
    const double t2 = now_seconds();
    t_single += t1 - t0;
    t_threaded += t2 - t1;
    best_single = std::min(best_single, t1 - t0);
    best_threaded = std::min(best_threaded, t2 - t1);
    state.SetIterationTime(t2 - t1);
  }
  if (single.evaluate(MomentMethod::exact, p.mean, p.cov, a) != MomentStatus::success ||
      threaded.evaluate(MomentMethod::exact, p.mean, p.cov, b) != MomentStatus::success) {
    state.SkipWithError("evaluation failed");
    return;
  }
  if (!(a.mean == b.mean && a.cov == b.cov && a.cross_cov == b.cross_cov &&
        a.cross_gain == b.cross_gain)) {
    state.SkipWithError("the threaded moments differ from the single-threaded ones");
    return;
  }
  const double n = double(state.iterations());
  state.counters["single_us"] = 1e6 * t_single / n;
  state.counters["speed_up"] = t_single / t_threaded;
  state.counters["speed_up_best"] = best_single / best_threaded;
  state.counters["round_trip_ns"] = round_trip_ns();
  state.SetLabel(std::to_string(threads) + " threads, " + to_string(single.simd_path()));
}

// ---------------------------------------------------------------------------------------------
// The floor of one exact evaluation: its exponentials by the fastest vectorised exp of this
// CPU and its depth-D products by Eigen compiled for this CPU's widest ISA, with nothing else
// (no exponent assembly, reductions, checks or per-output set-up).
//
// Counted from detail/exact_moments.hpp and detail/panel_pair_reduction.hpp (the GEMM-panel
// path, D > small_dim_max), for nz outputs of Ni points in D dimensions:
//   exponentials: (10a) one qτ per dictionary point, Σi Ni; (10f) for i = j the lower triangle
//     of Qii with its diagonal (Qii symmetric), Ni(Ni + 1)/2, and for i < j all of Qij, Ni Nj.
//     D does not enter; the flat small-D path exponentiates the same entries.
//   products (depth D; 2 flops per multiply–add): per output the triangular solve L⁻¹ζi,
//     D² Ni; per pair (Hii − Λi⁻¹)ζi, Hij ζj and, for i ≠ j, (Hjj − Λj⁻¹)ζj, each
//     2 D² N; and ζiᵀ(Hij ζj), built in column panels of width P: 2 D Ni Nj for i ≠ j,
//     for i = j 2 D Σ_panels (Ni − c0) nc (every row from the panel's first column down, so
//     the upper part of each diagonal block too: more than the lower triangle's
//     2 D Ni(Ni + 1)/2).
//   Not counted, not in the floor: the reductions sum(Qii ∘ Wi) and βiᵀQijβj (one
//   multiply–add per Q entry, depth N), the O(D N) column sums ζτᵀ(·)ζτ of the row and column
//   terms and the norms and ζ(βq) of (10a, d), and the O(D³) per-pair factorisations.
double exact_moment_exps(const std::vector<Index>& sizes) {
  double e = 0;
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    const double ni = double(sizes[i]);
    e += ni + ni * (ni + 1) / 2;
    for (std::size_t j = i + 1; j < sizes.size(); ++j) e += ni * double(sizes[j]);
  }
  return e;
}

double exact_moment_flops(const std::vector<Index>& sizes, Index dim, Index panel) {
  const double d = double(dim);
  double f = 0;
  for (Index n : sizes) f += d * d * double(n);
  for (std::size_t i = 0; i < sizes.size(); ++i)
    for (std::size_t j = i; j < sizes.size(); ++j) {
      const Index ni = sizes[i], nj = sizes[j];
      if (i == j) {
        f += 2 * (2 * d * d * double(ni));
        for (Index c0 = 0; c0 < ni; c0 += panel)
          f += 2 * d * double(ni - c0) * double(std::min(panel, ni - c0));
      } else {
        f += 2 * d * d * double(ni + 2 * nj) + 2 * d * double(ni) * double(nj);
      }
    }
  return f;
}

enum class FloorIsa { best, baseline, avx2, avx512 };

// The evaluator's kernels for the floor of `isa`.
SimdPath evaluator_path(FloorIsa isa) {
  switch (isa) {
    case FloorIsa::baseline:
      return SimdPath::baseline;
    case FloorIsa::avx2:
      return SimdPath::avx2;
    case FloorIsa::avx512:
      return SimdPath::avx512;
    case FloorIsa::best:
      break;
  }
  return widest_simd_path();
}

// The floor kernels of `isa` if this build has them and this CPU runs them, else nullptr;
// best: those of the widest such ISA.
const gpmpc_floor::Kernels* floor_kernels(FloorIsa isa) {
  if (isa == FloorIsa::best) {
    for (FloorIsa i : {FloorIsa::avx512, FloorIsa::avx2})
      if (const gpmpc_floor::Kernels* k = floor_kernels(i)) return k;
    return gpmpc_floor_kernels_baseline();
  }
#if defined(GPMPC_FLOOR_HAS_AVX512)
  if (isa == FloorIsa::avx512 && __builtin_cpu_supports("avx512f") &&
      __builtin_cpu_supports("avx512dq") && __builtin_cpu_supports("fma"))
    return gpmpc_floor_kernels_avx512();
#endif
#if defined(GPMPC_FLOOR_HAS_AVX2)
  if (isa == FloorIsa::avx2 && __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma"))
    return gpmpc_floor_kernels_avx2();
#endif
  return isa == FloorIsa::baseline ? gpmpc_floor_kernels_baseline() : nullptr;
}

// Preemption on a shared machine lengthens each part of the floor's loop in proportion to its
// duration, so the ratio of the means stays fair; the ratio of the fastest iterations is
// reported too (now_seconds(): wall-clock time, as above).

// Largest relative error of exp against std::exp on [-40, 1] (the arguments of (10f) are
// bounded above by log(σi²σj²)), so that the floor is timed on a correct kernel.
double exp_error(void (*exp)(const double*, double*, std::ptrdiff_t)) {
  std::vector<double> x(1003), y(x.size());
  for (std::size_t k = 0; k < x.size(); ++k) x[k] = -40.0 + 41.0 * double(k) / double(x.size());
  exp(x.data(), y.data(), std::ptrdiff_t(x.size()));
  double err = 0;
  for (std::size_t k = 0; k < x.size(); ++k)
    err = std::max(err, std::abs(y[k] - std::exp(x[k])) / std::exp(x[k]));
  return err;
}

/// One exact evaluation (as BM_ExactMoments, its kernels at the SimdPath of the ISA) and its
/// floor, timed in the same loop: the floor's exponentials in runs of 2048 (L1-resident), by
/// the fastest of the Cody–Waite kernel, libmvec and SLEEF, and its products (counted above).
/// The reported time is the floor's; floor_ratio = evaluator / floor. `best` is the floor
/// proper (the widest ISA this CPU runs); the others show what each ISA gives.
void BM_ExactMomentsFloor(benchmark::State& state, FloorIsa isa) {
  const Problem& p = qarm_sized();
  std::vector<Index> sizes;
  for (Index i = 0; i < p.model.output_dim(); ++i) sizes.push_back(p.model.output(i).size());
  const Index dim = p.model.input_dim();
  const Index panel = MomentEvaluator::panel_width;
  const double exps = exact_moment_exps(sizes);
  const double flops = exact_moment_flops(sizes, dim, panel);

  const gpmpc_floor::Kernels* kernels = floor_kernels(isa);
  if (kernels == nullptr) {
    state.SkipWithError("this ISA is not built or not supported by this CPU");
    return;
  }
  const gpmpc_floor::Kernels& k = *kernels;
  std::vector<std::ptrdiff_t> plan_sizes(sizes.begin(), sizes.end());
  void* plan = k.products_create(dim, plan_sizes.data(), std::ptrdiff_t(sizes.size()), panel);
  if (k.products_flops(plan) != flops) {
    k.products_destroy(plan);
    state.SkipWithError("the floor's products do not match the counted flops");
    return;
  }
  for (auto* f : {k.exp, k.exp_libmvec, k.exp_sleef})
    if (f != nullptr && !(exp_error(f) <= 4 * std::numeric_limits<double>::epsilon())) {
      k.products_destroy(plan);
      state.SkipWithError("a floor exp kernel is inaccurate");
      return;
    }

  constexpr std::ptrdiff_t run = 2048;
  std::vector<double> x(run), y(run);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-12.0, 1.0);
  for (double& v : x) v = u(rng);
  const auto n_exps = std::ptrdiff_t(exps);
  auto exp_all = [&](void (*f)(const double*, double*, std::ptrdiff_t)) {
    for (std::ptrdiff_t done = 0; done < n_exps; done += run) {
      f(x.data(), y.data(), std::min(run, n_exps - done));
      benchmark::DoNotOptimize(y.data());
      benchmark::ClobberMemory();
    }
  };

  // Every exp of this ISA, each timed in every iteration; the floor takes the fastest, chosen
  // once before the loop so that every iteration's floor uses the same.
  struct ExpCandidate {
    const char* name;
    void (*exp)(const double*, double*, std::ptrdiff_t);
    double total = 0, best = 1e30;
  };
  std::vector<ExpCandidate> candidates = {{"Cody-Waite", k.exp}};
  if (k.exp_libmvec != nullptr) candidates.push_back({"libmvec", k.exp_libmvec});
  if (k.exp_sleef != nullptr) candidates.push_back({"SLEEF", k.exp_sleef});
  std::size_t fastest = 0;
  {
    std::vector<double> warm(candidates.size(), 1e30);
    for (int r = 0; r < 50; ++r)
      for (std::size_t c = 0; c < candidates.size(); ++c) {
        const double t0 = now_seconds();
        exp_all(candidates[c].exp);
        warm[c] = std::min(warm[c], now_seconds() - t0);
      }
    fastest = std::size_t(std::min_element(warm.begin(), warm.end()) - warm.begin());
  }

  const SimdPath path = evaluator_path(isa);
  MomentEvaluator ev(p.model);
  ev.set_simd_path(path);
  Moments out = ev.make_result();
  double t_eval = 0, t_prod = 0, t_whole = 0;
  double best_eval = 1e30, best_prod = 1e30;
  for (auto _ : state) {
    const double t0 = now_seconds();
    const MomentStatus s = ev.evaluate(MomentMethod::exact, p.mean, p.cov, out);
    benchmark::DoNotOptimize(s);
    benchmark::DoNotOptimize(out.cov.data());
    benchmark::ClobberMemory();
    const double t1 = now_seconds();
    double t_fastest = 0;
    for (std::size_t c = 0; c < candidates.size(); ++c) {
      const double e0 = now_seconds();
      exp_all(candidates[c].exp);
      const double e = now_seconds() - e0;
      candidates[c].total += e;
      candidates[c].best = std::min(candidates[c].best, e);
      if (c == fastest) t_fastest = e;
    }
    const double t3 = now_seconds();
    benchmark::DoNotOptimize(k.products_run(plan));
    const double t4 = now_seconds();
    t_eval += t1 - t0;
    t_prod += t4 - t3;
    best_eval = std::min(best_eval, t1 - t0);
    best_prod = std::min(best_prod, t4 - t3);
    benchmark::DoNotOptimize(k.whole_gemm_run(plan));
    t_whole += now_seconds() - t4;
    state.SetIterationTime(t_fastest + (t4 - t3));
  }
  const double whole_flops = k.whole_gemm_flops(plan);
  k.products_destroy(plan);
  if (ev.evaluate(MomentMethod::exact, p.mean, p.cov, out) != MomentStatus::success) {
    state.SkipWithError("evaluation failed");
    return;
  }

  const double n = double(state.iterations());
  const double exp_mean = candidates[fastest].total / n, prod_mean = t_prod / n;
  const double eval_mean = t_eval / n, floor_mean = exp_mean + prod_mean;
  const double floor_best = candidates[fastest].best + best_prod;
  auto us = [](double seconds) { return benchmark::Counter(1e6 * seconds); };
  state.counters["exps"] = exps;
  state.counters["flops"] = flops;
  state.counters["evaluator_us"] = us(eval_mean);
  state.counters["exp_us"] = us(exp_mean);
  for (const ExpCandidate& c : candidates) {
    const std::string name = c.exp == k.exp ? "kernel" : c.exp == k.exp_sleef ? "sleef" : "libmvec";
    state.counters["exp_" + name + "_us"] = us(c.total / n);
  }
  state.counters["exp_ns_per_double"] = 1e9 * exp_mean / exps;
  state.counters["products_us"] = us(prod_mean);
  state.counters["products_gflops"] = 1e-9 * flops / prod_mean;
  state.counters["whole_gemm_gflops"] = 1e-9 * whole_flops * n / t_whole;
  state.counters["floor_us"] = us(floor_mean);
  state.counters["floor_ratio"] = eval_mean / floor_mean;
  // The same from each part's fastest iteration, less sensitive to preemption.
  state.counters["floor_ratio_best"] = best_eval / floor_best;
  state.SetLabel(std::string(k.isa) + ", exp: " + candidates[fastest].name +
                 ", evaluator: " + to_string(path));
}

BENCHMARK(BM_ExactMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsPath, baseline, SimdPath::baseline)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsPath, avx2, SimdPath::avx2)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsPath, avx512, SimdPath::avx512)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_TaylorMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_MeanEquivalentMoments)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_ExactMomentsVanderpolSized)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsThreads, qarm_sized_2, qarm_sized, 2)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsThreads, vanderpol_sized_2, vanderpol_sized, 2)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsFloor, best, FloorIsa::best)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsFloor, baseline, FloorIsa::baseline)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsFloor, avx2, FloorIsa::avx2)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_ExactMomentsFloor, avx512, FloorIsa::avx512)
    ->UseManualTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace

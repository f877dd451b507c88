// ThreadPool (every item once, on the caller and the workers, a throwing task contained, a
// concurrent caller served on its own thread) and the threaded exact moments: bitwise the
// single-threaded moments (compared with ==) for every SimdPath this CPU runs, several pool
// sizes and seeds, at the QArm's size and with the corner cases of the chunks (an empty
// dictionary, dictionaries that are no multiple of a chunk, a model rewritten in place), and
// a propagation on a GpSystem with a moment thread pool.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <random>
#include <stdexcept>
#include <thread>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/model/propagation.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/parallel/thread_pool.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {

// ---- ThreadPool ------------------------------------------------------------------------------

// Every item runs exactly once, with a thread index in range, over many calls of different
// sizes (the workers see consecutive jobs while still spinning, and after sleeping).
TEST(ThreadPool, RunsEveryItemExactlyOnce) {
  for (int threads : {1, 2, 3}) {
    ThreadPool pool(threads, std::chrono::microseconds(threads == 3 ? 0 : 200));
    EXPECT_EQ(pool.thread_count(), threads);
    std::vector<std::atomic<int>> runs(97);
    std::atomic<int> bad_thread{0};
    for (int call = 0; call < 300; ++call) {
      const Index count = 1 + call % 97;
      for (auto& r : runs) r.store(0);
      const bool ok = pool.for_each(count, [&](Index item, int thread) {
        runs[static_cast<std::size_t>(item)].fetch_add(1);
        if (thread < 0 || thread >= threads) bad_thread.fetch_add(1);
      });
      ASSERT_TRUE(ok);
      for (Index k = 0; k < 97; ++k)
        ASSERT_EQ(runs[static_cast<std::size_t>(k)].load(), k < count ? 1 : 0)
            << threads << " threads, call " << call << ", item " << k;
      if (call % 50 == 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    EXPECT_EQ(bad_thread.load(), 0);
    EXPECT_TRUE(pool.for_each(0, [](Index, int) { FAIL() << "no item to run"; }));
  }
}

// With two threads and items that wait for each other, both threads must take part.
TEST(ThreadPool, WorkersTakePart) {
  ThreadPool pool(2);
  std::atomic<int> arrived{0};
  std::atomic<bool> met{false};
  pool.for_each(2, [&](Index, int) {
    arrived.fetch_add(1);
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (arrived.load() < 2 && std::chrono::steady_clock::now() < give_up) {
    }
    if (arrived.load() == 2) met.store(true);
  });
  EXPECT_TRUE(met.load()) << "the two items never ran at the same time";
}

// A thread held up in one item of its lane leaves the rest of that lane to the others: item 1
// (of the worker's lane, or taken from it by the caller) waits until the lane's other items
// have run, which only another thread can do.
TEST(ThreadPool, AHeldUpThreadsLaneIsTakenByTheOthers) {
  ThreadPool pool(2);
  constexpr Index count = 21;  // lane 1: items 1, 3, …, 19
  std::atomic<int> others_done{0};
  std::atomic<bool> met{false};
  pool.for_each(count, [&](Index item, int) {
    if (item % 2 == 0) return;
    if (item != 1) {
      others_done.fetch_add(1);
      return;
    }
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (others_done.load() < count / 2 - 1 && std::chrono::steady_clock::now() < give_up) {
    }
    met.store(others_done.load() == count / 2 - 1);
  });
  EXPECT_TRUE(met.load()) << "the held-up lane's other items were not taken";
}

TEST(ThreadPool, ThrowingTaskIsReportedAndTheOtherItemsRun) {
  ThreadPool pool(2);
  std::atomic<int> runs{0};
  const bool ok = pool.for_each(40, [&](Index item, int) {
    runs.fetch_add(1);
    if (item == 17) throw std::runtime_error("item 17");
  });
  EXPECT_FALSE(ok);
  EXPECT_EQ(runs.load(), 40);
  EXPECT_TRUE(pool.for_each(5, [](Index, int) {}));  // the pool still works
}

// A second caller while the pool is busy runs its items itself (thread index 0).
TEST(ThreadPool, ConcurrentCallersEachGetEveryItem) {
  ThreadPool pool(2);
  std::atomic<long> sums[2] = {{0}, {0}};
  auto caller = [&](int who) {
    for (int call = 0; call < 200; ++call)
      pool.for_each(50, [&](Index item, int) { sums[who].fetch_add(item + 1); });
  };
  std::thread other(caller, 1);
  caller(0);
  other.join();
  EXPECT_EQ(sums[0].load(), 200L * 50 * 51 / 2);
  EXPECT_EQ(sums[1].load(), 200L * 50 * 51 / 2);
}

TEST(ThreadPool, RejectsNoThreadsAndNegativeSpin) {
  EXPECT_THROW(ThreadPool(0), std::invalid_argument);
  EXPECT_THROW(ThreadPool(2, std::chrono::microseconds(-1)), std::invalid_argument);
}

// ---- threaded exact moments ------------------------------------------------------------------

std::vector<SimdPath> supported_paths() {
  std::vector<SimdPath> paths;
  for (SimdPath p : {SimdPath::baseline, SimdPath::avx2, SimdPath::avx512})
    if (simd_path_supported(p)) paths.push_back(p);
  return paths;
}

// Every entry of two results bitwise equal (== on doubles; NaN would fail too).
void expect_identical(const Moments& a, const Moments& b, const std::string& where) {
  auto same = [](const auto& x, const auto& y) {
    if (x.rows() != y.rows() || x.cols() != y.cols()) return false;
    for (Index c = 0; c < x.cols(); ++c)
      for (Index r = 0; r < x.rows(); ++r)
        if (!(x(r, c) == y(r, c))) return false;
    return true;
  };
  EXPECT_TRUE(same(a.mean, b.mean)) << where << ": mean";
  EXPECT_TRUE(same(a.cov, b.cov)) << where << ": cov";
  EXPECT_TRUE(same(a.cross_cov, b.cross_cov)) << where << ": cross_cov";
  EXPECT_TRUE(same(a.cross_gain, b.cross_gain)) << where << ": cross_gain";
}

// The moments of `model` at several inputs by one evaluator per pool size (none, 2, 3
// threads), on each SimdPath, compared with ==.
void expect_threads_change_no_bit(const GpModel& model, std::mt19937_64& rng,
                                  const std::string& name) {
  const Index dim = model.input_dim();
  auto two = std::make_shared<ThreadPool>(2);
  auto three = std::make_shared<ThreadPool>(3, std::chrono::microseconds(0));  // sleeps at once
  for (SimdPath path : supported_paths()) {
    MomentEvaluator single(model, Noise::include), on_two(model, Noise::include),
        on_three(model, Noise::include);
    for (MomentEvaluator* ev : {&single, &on_two, &on_three}) ev->set_simd_path(path);
    on_two.set_thread_pool(two);
    on_three.set_thread_pool(three);
    for (int trial = 0; trial < 4; ++trial) {
      const VectorXd mean = test::random_vector(rng, dim, 1.0);
      const MatrixXd cov = test::random_covariance(rng, dim, trial % 2 ? dim : dim / 2, 0.3);
      Moments a = single.make_result(), b = a, c = a;
      ASSERT_EQ(single.evaluate(MomentMethod::exact, mean, cov, a), MomentStatus::success);
      ASSERT_EQ(on_two.evaluate(MomentMethod::exact, mean, cov, b), MomentStatus::success);
      ASSERT_EQ(on_three.evaluate(MomentMethod::exact, mean, cov, c), MomentStatus::success);
      const std::string where = name + ", " + to_string(path) + ", trial " + std::to_string(trial);
      expect_identical(a, b, where + ", 2 threads");
      expect_identical(a, c, where + ", 3 threads");
      EXPECT_GT(a.cov(0, 0), 0) << where;
    }
  }
}

// The QArm's GP: three outputs on D = 10 with dictionaries of 200, 30 and 100 points.
TEST(ThreadedMoments, BitwiseSingleThreadedAtQarmSize) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    std::mt19937_64 rng(seed);
    const GpModel model = test::random_gp_model(rng, 10, {200, 30, 100});
    expect_threads_change_no_bit(model, rng, "seed " + std::to_string(seed));
  }
}

// Small input dimensions with dictionaries large enough to share (above
// PairChunks::parallel_entries_min): the SIMD paths' tiles take the pool at every D, the
// baseline path's flat layout stays on the caller.
TEST(ThreadedMoments, BitwiseSingleThreadedAtSmallDimensions) {
  for (const Index dim : {1, 2, 4}) {
    std::mt19937_64 rng(40 + static_cast<unsigned>(dim));
    const GpModel model = test::random_gp_model(rng, dim, {150, 60});
    expect_threads_change_no_bit(model, rng, "D " + std::to_string(dim));
  }
}

// Dictionaries of 1, 33 (a chunk and one column), 0 (the prior) and 150 points, with prior
// means and output scales.
TEST(ThreadedMoments, BitwiseSingleThreadedWithRaggedAndEmptyDictionaries) {
  std::mt19937_64 rng(7);
  const GpModel base = test::random_gp_model(rng, 6, {1, 33, 0, 150});
  const GpModel model =
      test::with_scalings(base, {{0.5, 2.0}, {-1.0, 0.3}, {0.0, 1.0}, {2.0, 1.5}});
  expect_threads_change_no_bit(model, rng, "ragged");
}

// The model rewritten in place (smaller dictionaries) between evaluations: the chunks follow.
TEST(ThreadedMoments, FollowsTheModelRewrittenInPlace) {
  std::mt19937_64 rng(11);
  GpModel model = test::random_gp_model(rng, 8, {120, 64});
  model.reserve(200);
  auto pool = std::make_shared<ThreadPool>(2);
  MomentEvaluator single(model), threaded(model);
  threaded.set_thread_pool(pool);
  const VectorXd mean = test::random_vector(rng, 8, 1.0);
  const MatrixXd cov = test::random_covariance(rng, 8, 8, 0.3);
  for (const std::vector<Index>& sizes : {std::vector<Index>{90, 150}, {200, 7}}) {
    model.assign(test::random_gp_model(rng, 8, sizes));
    Moments a = single.make_result(), b = a;
    ASSERT_EQ(single.evaluate(MomentMethod::exact, mean, cov, a), MomentStatus::success);
    ASSERT_EQ(threaded.evaluate(MomentMethod::exact, mean, cov, b), MomentStatus::success);
    expect_identical(a, b, "sizes " + std::to_string(sizes[0]) + ", " + std::to_string(sizes[1]));
  }
}

// A non-PSD Σw is reported, not computed, with or without threads.
TEST(ThreadedMoments, StatusesAsSingleThreaded) {
  std::mt19937_64 rng(5);
  const GpModel model = test::random_gp_model(rng, 10, {200, 30, 100});
  MomentEvaluator ev(model);
  ev.set_thread_pool(std::make_shared<ThreadPool>(2));
  Moments out = ev.make_result();
  MatrixXd cov = -MatrixXd::Identity(10, 10);
  EXPECT_EQ(ev.evaluate(MomentMethod::exact, VectorXd::Zero(10), cov, out),
            MomentStatus::covariance_not_psd);
  EXPECT_TRUE(out.cov.isZero(0));
}

TEST(ThreadedMoments, AdEvaluatorRejectsAPool) {
  std::mt19937_64 rng(3);
  const GpModelTpl<AutoDiff> model = test::random_gp_model(rng, 5, {10}).cast<AutoDiff>();
  MomentEvaluatorTpl<AutoDiff> ev(model);
  EXPECT_THROW(ev.set_thread_pool(std::make_shared<ThreadPool>(2)), std::invalid_argument);
  EXPECT_NO_THROW(ev.set_thread_pool(nullptr));
}

// ---- GpSystem::set_moment_thread_pool ------------------------------------------------------

// x+ = 0.9 x + 0.1 Bu u + Bd g(S w) with nx = 8, nu = 4 and the QArm-sized GP on 10 of the 12
// entries of w: a propagation on a system with a pool is bitwise that without.
TEST(ThreadedMoments, PropagationOnASystemWithAPoolIsBitwiseTheSame) {
  const Index nx = 8, nu = 4, d = 10, horizon = 6;
  NominalDynamics nominal(nx, nu, [](const auto& x, const auto& u, auto& xn) {
    for (Index r = 0; r < 8; ++r) xn[r] = 0.9 * x[r] + 0.1 * u[r % 4];
  });
  std::mt19937_64 rng(13);
  auto gp = std::make_shared<const GpModel>(test::random_gp_model(rng, d, {200, 30, 100}));
  MatrixXd selection = MatrixXd::Zero(d, nx + nu);
  for (Index k = 0; k < d; ++k) selection(k, k + 1) = 1;
  const MatrixXd bd = 0.1 * MatrixXd::Ones(nx, 3);
  GpSystem single(nominal, gp, bd, selection), threaded(nominal, gp, bd, selection);
  const auto pool = std::make_shared<ThreadPool>(2);
  threaded.set_moment_thread_pool(pool);
  EXPECT_THROW(GpSystem(nominal).set_moment_thread_pool(std::make_shared<ThreadPool>(2)),
               std::invalid_argument);

  Propagator a(single, horizon), b(threaded, horizon);
  Trajectory ta = a.make_trajectory(), tb = b.make_trajectory();
  const VectorXd x0 = test::random_vector(rng, nx, 0.5);
  const MatrixXd cov0 = test::random_covariance(rng, nx, nx, 0.05);
  const MatrixXd inputs = 0.3 * MatrixXd::Ones(nu, horizon);
  ASSERT_EQ(a.propagate(MomentMethod::exact, x0, cov0, inputs, ta), PropagationStatus::success);
  const std::uint32_t calls_before = pool->shared_calls();
  ASSERT_EQ(b.propagate(MomentMethod::exact, x0, cov0, inputs, tb), PropagationStatus::success);
  // The system handed its pool to the propagator's evaluator: two calls per stage (set-up,
  // chunks) reached the workers.
  EXPECT_EQ(pool->shared_calls() - calls_before, std::uint32_t(2 * horizon));
  for (Index k = 0; k <= horizon; ++k) {
    const auto s = static_cast<std::size_t>(k);
    EXPECT_TRUE(ta.state_mean[s] == tb.state_mean[s]) << "stage " << k;
    EXPECT_TRUE(ta.state_cov[s] == tb.state_cov[s]) << "stage " << k;
  }
  EXPECT_GT(ta.state_cov.back().trace(), 0.0);
}

}  // namespace
}  // namespace gpmpc

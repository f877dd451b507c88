// ThreadPool (every item once, on the caller and the workers, a throwing task contained, a
// concurrent caller served on its own thread), LanePlan and the deal of the pair chunks to the
// threads (each pair on one thread where the balance allows), and the threaded exact moments:
// bitwise the single-threaded moments (compared with ==) for every SimdPath this CPU runs, several
// pool sizes and seeds, at the QArm's size and with the corner cases of the chunks (an empty
// dictionary, dictionaries that are no multiple of a chunk, a model rewritten in place), and
// a propagation on a GpSystem with a moment thread pool.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <stdexcept>
#include <thread>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/model/gp_system.hpp"
#include "gpmpc/model/propagation.hpp"
#include "gpmpc/moments/detail/pair_chunks.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/parallel/lane_plan.hpp"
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

// ---- LanePlan and the deal of the chunks ----------------------------------------------------

// Thread t's k-th item is index k·T + t of the call (the pool's lane t), the shorter lists
// padded with −1.
TEST(LanePlan, LaysTheThreadsListsOutAsThePoolsLanes) {
  LanePlan plan(3, 8);
  plan.add(0, 10, 5.0);
  plan.add(1, 11, 1.0);
  plan.add(1, 12, 1.0);
  plan.add(2, 13, 3.0);
  EXPECT_EQ(plan.size(), 4);
  EXPECT_EQ(plan.least_loaded(), 1);  // loads 5, 2, 3
  ASSERT_EQ(plan.call_size(), 6);
  const std::vector<Index> lanes = {10, 11, 13, -1, 12, -1};
  for (Index k = 0; k < 6; ++k) EXPECT_EQ(plan.item(k), lanes[static_cast<std::size_t>(k)]);
  plan.clear();
  EXPECT_EQ(plan.call_size(), 0);
  plan.add(2, 7, 1.0);
  ASSERT_EQ(plan.call_size(), 3);
  EXPECT_EQ(plan.item(0), -1);
  EXPECT_EQ(plan.item(1), -1);
  EXPECT_EQ(plan.item(2), 7);
  EXPECT_THROW(LanePlan(0, 1), std::invalid_argument);
}

// What each thread reduces when every thread runs just its own lane.
struct DealtChunks {
  std::vector<double> load;             // Q entries per thread
  std::vector<std::vector<int>> pairs;  // the threads of each pair's chunks
  std::vector<Index> columns;           // columns reduced per pair
  double largest_chunk = 0;
};

DealtChunks deal(const std::vector<Index>& sizes, int threads) {
  using detail::PairChunks;
  std::vector<PairChunks::PairShape> shapes;
  for (std::size_t i = 0; i < sizes.size(); ++i)
    for (std::size_t j = i; j < sizes.size(); ++j) shapes.push_back({sizes[i], sizes[j], i == j});
  const auto pairs = static_cast<Index>(shapes.size());
  auto shape = [&](Index k) { return shapes[static_cast<std::size_t>(k)]; };
  PairChunks chunks(pairs, [&](Index k) { return shape(k).cols; });
  chunks.rebuild(pairs, shape);
  chunks.set_threads(threads);
  DealtChunks dealt{std::vector<double>(static_cast<std::size_t>(threads), 0.0),
                    std::vector<std::vector<int>>(shapes.size()),
                    std::vector<Index>(shapes.size(), 0)};
  auto run_lanes = [&](Index count, const auto& task) {
    for (Index index = 0; index < count; ++index) task(index, static_cast<int>(index % threads));
    return true;
  };
  auto reduce_chunk = [&](Index pair, Index begin, Index end, int thread) {
    const PairChunks::PairShape s = shape(pair);
    const double entries = double(s.same ? s.rows - begin : s.rows) * double(end - begin);
    dealt.load[static_cast<std::size_t>(thread)] += entries;
    dealt.largest_chunk = std::max(dealt.largest_chunk, entries);
    auto& on = dealt.pairs[static_cast<std::size_t>(pair)];
    if (std::find(on.begin(), on.end(), thread) == on.end()) on.push_back(thread);
    if (begin == 0) {
      EXPECT_EQ(thread, chunks.owner(pair)) << "pair " << pair;
    }
    dealt.columns[static_cast<std::size_t>(pair)] += end - begin;
    return 0.0;
  };
  Eigen::VectorXd sums(pairs);
  chunks.reduce(run_lanes, reduce_chunk, sums);
  for (Index k = 0; k < pairs; ++k)
    EXPECT_EQ(dealt.columns[static_cast<std::size_t>(k)], shape(k).cols) << "pair " << k;
  return dealt;
}

// At the QArm's sizes every thread's share is within a chunk of an even share, and at most
// T − 1 pairs are split between threads (the rest stay with the thread that builds their
// exponents); a single pair is split evenly.
TEST(PairChunks, DealsEachPairToOneThreadWhereTheBalanceAllows) {
  for (const std::vector<Index>& sizes : std::vector<std::vector<Index>>{{200, 30, 100}, {200}}) {
    for (const int threads : {1, 2, 3}) {
      const DealtChunks dealt = deal(sizes, threads);
      double entries = 0;
      for (const double l : dealt.load) entries += l;
      int split = 0;
      for (const auto& on : dealt.pairs) split += on.size() > 1;
      for (const double l : dealt.load)
        EXPECT_LE(std::abs(l - entries / threads), dealt.largest_chunk)
            << sizes.size() << " outputs, " << threads << " threads";
      EXPECT_LE(split, threads - 1) << sizes.size() << " outputs, " << threads << " threads";
    }
  }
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

/// \file
/// ThreadPool: persistent worker threads that share out the items of one call among themselves
/// and the caller, without allocation, for the real-time paths (the exact moments'
/// reductions, MomentEvaluatorTpl::set_thread_pool).
#pragma once

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <stdexcept>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// A result slot on a cache line of its own: the slots of items that run on different threads
/// (ThreadPool::for_each()) then never share a line, which would move between the cores at
/// every write.
template <typename T>
struct alignas(64) CacheLineSlot {
  T value{};  ///< The slot's value.
};

/// A fixed set of threads that runs `task(item, thread)` for every item of a call to
/// for_each(), the calling thread taking part. Built for tasks of tens of microseconds: the
/// workers are created once, wait for the next call by spinning for `spin` and only then
/// sleep on a condition variable, and a call neither allocates nor blocks on a lock (unless a
/// worker sleeps, when it is woken by one notify).
///
/// Each thread has its lane of items — thread t the items t, t + T, t + 2T, … of T threads —
/// and claims them in order from a counter of its own; a thread whose lane is empty takes the
/// unclaimed items of the others' lanes. So with every thread running, the threads exchange
/// only the call itself and its end: a claim stays in the claimer's cache (between two cores
/// a cache line takes 0.1–0.3 µs to move, a shared counter would move once per item), and a
/// worker that is late or preempted only leaves more items to the others.
///
/// Which thread runs an item depends on timing; what it computes must not. Determinism is the
/// caller's contract: each item writes only its own result slot (the thread index selects a
/// scratch workspace), and the caller combines the slots in a fixed order after for_each().
/// Then results are bitwise the same for every thread count.
///
/// One call at a time: a for_each() issued while another is running (from a second thread)
/// runs all its items on its own caller, with thread index 0. Exceptions never leave a worker:
/// a task that throws makes for_each() return false once every item has run.
class ThreadPool {
 public:
  /// How long an idle worker spins before it sleeps, by default: longer than the gaps between
  /// the evaluations of one propagation, short enough not to hold a core between control
  /// cycles.
  static constexpr std::chrono::microseconds default_spin{200};

  /// Starts threads − 1 workers (the caller of for_each() is the other).
  /// \param threads  ≥ 1; 1 runs every item on the caller.
  /// \param spin     how long an idle worker polls for work before it sleeps (≥ 0).
  /// \throws std::invalid_argument if threads < 1 or spin < 0.
  explicit ThreadPool(int threads, std::chrono::microseconds spin = default_spin)
      : spin_(checked_spin(spin)), lanes_(static_cast<std::size_t>(std::max(threads, 1))) {
    if (threads < 1)
      throw std::invalid_argument("ThreadPool: threads must be >= 1, got " +
                                  std::to_string(threads));
    workers_.reserve(static_cast<std::size_t>(threads - 1));
    try {
      for (int t = 1; t < threads; ++t) workers_.emplace_back([this, t] { work(t); });
    } catch (...) {  // std::system_error: no thread could be started; join the others
      stop_and_join();
      throw;
    }
  }

  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  /// Stops and joins the workers (after the call in progress, if any).
  ~ThreadPool() { stop_and_join(); }

  /// The threads that run items: the workers and the caller.
  int thread_count() const { return static_cast<int>(workers_.size()) + 1; }
  /// The calls of for_each() handed to the workers so far (modulo 2³²; not those run on the
  /// caller alone): whether a pool is used at all, for tests and diagnostics.
  std::uint32_t shared_calls() const { return call_.load(std::memory_order_relaxed); }

  /// Runs task(item, thread) for every item in [0, count), each exactly once, on the caller
  /// (thread 0) and the workers (1 … thread_count() − 1); returns when all have finished.
  /// Each lane's items are claimed in increasing order: put the longest first, so that the
  /// lanes are balanced and the last items to start are short.
  /// \returns false if a task threw (the other items still ran).
  template <typename Task>
  bool for_each(Index count, Task&& task) {
    using Stored = std::remove_reference_t<Task>;
    return run(count, &invoke<Stored>, const_cast<void*>(static_cast<const void*>(&task)));
  }

 private:
  using Trampoline = bool (*)(void*, Index, int);

  // A lane's claim word: the call's number (32 bits), the lane's item count (16) and the
  // items claimed from it (16), so that a claim is one compare-exchange and succeeds only
  // for the call whose word it read. On a cache line of its own.
  struct alignas(64) Lane {
    std::atomic<std::uint64_t> word{0};
  };
  static constexpr std::uint64_t field_mask = 0xffffu;
  static constexpr Index lane_items_max = Index(field_mask);

  template <typename Task>
  static bool invoke(void* task, Index item, int thread) noexcept {
    try {
      (*static_cast<Task*>(task))(item, thread);
      return true;
    } catch (...) {
      return false;
    }
  }

  static std::chrono::microseconds checked_spin(std::chrono::microseconds spin) {
    if (spin.count() < 0)
      throw std::invalid_argument("ThreadPool: the spin time must be >= 0, got " +
                                  std::to_string(spin.count()) + " us");
    return spin;
  }

  // One poll of a wait: a pause for the first polls (a microsecond or two), then a yield, so
  // that a caller and a worker that share a core (a loaded machine) hand it to each other
  // instead of spinning out their time slices.
  static void relax(unsigned polls) {
#if defined(__x86_64__) || defined(__i386__)
    if (polls < 256) return __builtin_ia32_pause();
#endif
    (void)polls;
    std::this_thread::yield();
  }

  bool run(Index count, Trampoline fn, void* task) {
    if (count <= 0) return true;
    const auto threads = static_cast<Index>(lanes_.size());
    if (workers_.empty() || count == 1 || (count + threads - 1) / threads > lane_items_max ||
        busy_.exchange(true, std::memory_order_acquire))
      return run_on_caller(count, fn, task);
    const std::uint32_t call = call_.load(std::memory_order_relaxed) + 1;
    job_fn_.store(fn, std::memory_order_relaxed);
    job_task_.store(task, std::memory_order_relaxed);
    failed_.store(false, std::memory_order_relaxed);
    remaining_.store(count, std::memory_order_relaxed);
    for (Index t = 0; t < threads; ++t) {
      const auto items = static_cast<std::uint64_t>((count - t + threads - 1) / threads);
      lanes_[static_cast<std::size_t>(t)].word.store((std::uint64_t(call) << 32) | (items << 16),
                                                     std::memory_order_relaxed);
    }
    // Publishing the call number (release) publishes the job and the lanes.
    call_.store(call, std::memory_order_seq_cst);
    if (sleeping_.load(std::memory_order_seq_cst) > 0) {
      { std::lock_guard<std::mutex> lock(mutex_); }
      wake_.notify_all();
    }
    claim_and_run(call, 0);
    for (unsigned polls = 0; remaining_.load(std::memory_order_acquire) != 0; ++polls) relax(polls);
    const bool ok = !failed_.load(std::memory_order_relaxed);
    busy_.store(false, std::memory_order_release);
    return ok;
  }

  void stop_and_join() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_.store(true, std::memory_order_seq_cst);
    }
    wake_.notify_all();
    for (std::thread& w : workers_) w.join();
  }

  static bool run_on_caller(Index count, Trampoline fn, void* task) {
    bool ok = true;
    for (Index item = 0; item < count; ++item) ok = fn(task, item, 0) && ok;
    return ok;
  }

  // Claims the next item of `lane` for `call`: its index, or −1 if the lane has none left or
  // belongs to another call.
  Index claim(std::size_t lane, std::uint32_t call) {
    std::atomic<std::uint64_t>& word = lanes_[lane].word;
    std::uint64_t w = word.load(std::memory_order_acquire);
    while ((w >> 32) == call && (w & field_mask) < ((w >> 16) & field_mask)) {
      if (word.compare_exchange_weak(w, w + 1, std::memory_order_acq_rel,
                                     std::memory_order_acquire))
        return static_cast<Index>(lane) +
               static_cast<Index>(w & field_mask) * static_cast<Index>(lanes_.size());
    }
    return -1;
  }

  // Runs the items of `call`: this thread's lane, then what is left in the others'. The items
  // it ran are counted off at the end, in one step.
  void claim_and_run(std::uint32_t call, int thread) {
    const std::size_t lanes = lanes_.size();
    Index ran = 0;
    for (std::size_t k = 0; k < lanes; ++k) {
      const std::size_t lane = (static_cast<std::size_t>(thread) + k) % lanes;
      for (Index item = claim(lane, call); item >= 0; item = claim(lane, call), ++ran) {
        // The job cannot change before this item is counted off below.
        const Trampoline fn = job_fn_.load(std::memory_order_relaxed);
        void* task = job_task_.load(std::memory_order_relaxed);
        if (!fn(task, item, thread)) failed_.store(true, std::memory_order_relaxed);
      }
    }
    if (ran > 0) remaining_.fetch_sub(ran, std::memory_order_acq_rel);
  }

  void work(int thread) {
    std::uint32_t seen = 0;
    while (wait_for_work(seen)) {
      seen = call_.load(std::memory_order_acquire);
      claim_and_run(seen, thread);
    }
  }

  // Spins for spin_, then sleeps, until a call after `seen` was published (true) or the pool
  // stops.
  bool wait_for_work(std::uint32_t seen) {
    using Clock = std::chrono::steady_clock;
    const Clock::time_point deadline = Clock::now() + spin_;
    for (unsigned polls = 1;; ++polls) {
      if (stop_.load(std::memory_order_relaxed)) return false;
      if (call_.load(std::memory_order_acquire) != seen) return true;
      relax(polls);
      if (polls % 64 == 0 && Clock::now() >= deadline) break;
    }
    // The caller publishes, then reads sleeping_; this worker counts itself, then reads the
    // call number (all sequentially consistent): one of the two sees the other.
    std::unique_lock<std::mutex> lock(mutex_);
    sleeping_.fetch_add(1, std::memory_order_seq_cst);
    wake_.wait(lock, [&] {
      return stop_.load(std::memory_order_seq_cst) || call_.load(std::memory_order_seq_cst) != seen;
    });
    sleeping_.fetch_sub(1, std::memory_order_seq_cst);
    return !stop_.load(std::memory_order_relaxed);
  }

  const std::chrono::microseconds spin_;
  std::vector<std::thread> workers_;
  std::vector<Lane> lanes_;             // one per thread
  std::atomic<std::uint32_t> call_{0};  // the number of the last call published
  std::atomic<Trampoline> job_fn_{nullptr};
  std::atomic<void*> job_task_{nullptr};
  alignas(64) std::atomic<Index> remaining_{0};  // items of the current call not yet finished
  std::atomic<bool> failed_{false};              // a task of the current call threw
  std::atomic<bool> busy_{false};                // a for_each() is running
  std::atomic<bool> stop_{false};
  std::atomic<int> sleeping_{0};
  std::mutex mutex_;
  std::condition_variable wake_;
};

}  // namespace gpmpc

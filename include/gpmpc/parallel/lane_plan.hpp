/// \file
/// LanePlan: items dealt to the threads of a ThreadPool ahead of its calls, so that what one
/// call's item writes is read in the next call by the thread that wrote it.
#pragma once

#include <algorithm>
#include <cassert>
#include <cstddef>
#include <stdexcept>
#include <string>
#include <vector>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// A list of items per thread of a ThreadPool of T threads, laid out as the indices of one
/// ThreadPool::for_each() call. The pool's thread t claims the call's indices t, t + T,
/// t + 2T, … first, so index k·T + t maps to the k-th item of thread t's list, or to none (−1)
/// past that list's end. A thread that finishes its list early takes what is left of the
/// others' (the pool's lanes), so the plan decides where the work runs when every thread is
/// running, and no thread ever waits for another's list.
///
/// Built from costs: add() appends an item to a thread's list, least_loaded() tells where the
/// next one balances best. Sized at construction; clear() and add() do not allocate.
class LanePlan {
 public:
  /// A plan for one thread with no items.
  LanePlan() : LanePlan(1, 0) {}
  /// A plan for `threads` threads and at most `capacity` items.
  /// \throws std::invalid_argument if threads < 1 or capacity < 0.
  LanePlan(int threads, Index capacity)
      : threads_(checked_threads(threads)),
        capacity_(capacity),
        slots_(static_cast<std::size_t>(threads_) * static_cast<std::size_t>(capacity), -1),
        counts_(static_cast<std::size_t>(threads_), 0),
        loads_(static_cast<std::size_t>(threads_), 0.0) {
    if (capacity < 0)
      throw std::invalid_argument("LanePlan: capacity must be >= 0, got " +
                                  std::to_string(capacity));
  }

  /// Number of threads (lanes) of the plan.
  int threads() const { return threads_; }

  /// Removes every item.
  void clear() {
    std::fill_n(slots_.begin(), static_cast<std::ptrdiff_t>(call_size()), Index(-1));
    std::fill(counts_.begin(), counts_.end(), Index(0));
    std::fill(loads_.begin(), loads_.end(), 0.0);
    size_ = 0;
  }

  /// Appends `item` (≥ 0) of cost `cost` to the list of `thread`. At most `capacity` items in all.
  void add(int thread, Index item, double cost) {
    const auto t = static_cast<std::size_t>(thread);
    assert(size_ < capacity_ && item >= 0);
    slots_[static_cast<std::size_t>(counts_[t]) * static_cast<std::size_t>(threads_) + t] = item;
    ++counts_[t];
    loads_[t] += cost;
    ++size_;
  }

  /// The thread whose items cost least so far (the lowest index of equals).
  int least_loaded() const {
    return static_cast<int>(std::min_element(loads_.begin(), loads_.end()) - loads_.begin());
  }
  /// The cost of the items of `thread`.
  double load(int thread) const { return loads_[static_cast<std::size_t>(thread)]; }
  /// The items in all lists.
  Index size() const { return size_; }

  /// The length of a for_each() call that runs the plan: T × the longest list.
  Index call_size() const { return threads_ * *std::max_element(counts_.begin(), counts_.end()); }
  /// The item at index `k` of that call, or −1 (none).
  Index item(Index k) const { return slots_[static_cast<std::size_t>(k)]; }

 private:
  static int checked_threads(int threads) {
    if (threads < 1)
      throw std::invalid_argument("LanePlan: threads must be >= 1, got " + std::to_string(threads));
    return threads;
  }

  int threads_;
  Index capacity_;
  std::vector<Index> slots_;   // thread t's k-th item at k·T + t, −1 where none
  std::vector<Index> counts_;  // items per thread
  std::vector<double> loads_;  // cost per thread
  Index size_ = 0;
};

}  // namespace gpmpc

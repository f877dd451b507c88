/// \file
/// The fixed split of the exact moments' pair reductions (10f,g) into chunks of columns of
/// Qij: the unit of work that a ThreadPool shares out (MomentEvaluatorTpl::set_thread_pool).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "gpmpc/fwd.hpp"
#include "gpmpc/parallel/lane_plan.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc::detail {

/// Every output pair's Qij cut into chunks of `width` columns, each reduced to a partial sum of
/// its own, and the partial sums of a pair added in column order. The cut depends on the
/// dictionary sizes only, never on the thread count, and so the pair sums are bitwise the
/// same on one thread or many: threads change who reduces a chunk, not what is added in which
/// order.
///
/// The chunks are dealt to the threads (a LanePlan) so that each pair's chunks stay on one
/// thread where the balance allows: what a pair's chunks read (the exponent's terms, built
/// once per evaluation by the pair's owner()) then stays in that thread's cache. The chunks,
/// largest pair first and each pair's in column order (the first columns of a Qii have the
/// most rows below the diagonal), are cut into T runs of an even share each: every thread's
/// work is within a chunk of the share, and at most T − 1 pairs are split between threads.
/// Each thread runs its chunks in that order, so that the last to start are short. Sized for the
/// dictionaries' capacities; rebuild() and reduce() do not allocate.
class PairChunks {
 public:
  /// Columns per chunk: a multiple of every SIMD tile (panel_kernels.hpp) and the GEMM panel
  /// width (panel_pair_reduction.hpp), so that a chunk is whole tiles or one panel.
  static constexpr Index width = 32;
  /// Fewer Q entries than this in all pairs together are reduced on the caller alone: a
  /// hand-off to the pool costs about a microsecond, the reduction a nanosecond per entry.
  static constexpr double parallel_entries_min = 8192;

  /// What rebuild() needs of pair k: Qij is rows × cols, the lower triangle only if same.
  struct PairShape {
    Index rows = 0, cols = 0;
    bool same = false;
  };

  /// Storage for `pair_count` pairs whose Qij have at most the given column counts, dealt to
  /// one thread until set_threads().
  template <typename MaxCols>
  PairChunks(Index pair_count, const MaxCols& max_cols) {
    for (Index k = 0; k < pair_count; ++k) capacity_ += chunk_count(max_cols(k));
    chunks_.reserve(static_cast<std::size_t>(capacity_));
    partial_.resize(static_cast<std::size_t>(capacity_));
    first_.assign(static_cast<std::size_t>(pair_count) + 1, 0);
    pair_entries_.assign(static_cast<std::size_t>(pair_count), 0.0);
    owner_.assign(static_cast<std::size_t>(pair_count), 0);
    pair_order_.assign(static_cast<std::size_t>(pair_count), 0);
    plan_ = LanePlan(1, capacity_);
  }

  /// Deals the chunks to `threads` threads (a ThreadPool's thread_count()). Allocates.
  void set_threads(int threads) {
    plan_ = LanePlan(threads, capacity_);
    deal();
  }

  /// Cuts the pairs of the given shapes (`shape(k)`, k < pair_count), whose column counts fit
  /// those of construction, and deals the chunks to the threads.
  template <typename Shape>
  void rebuild(Index pair_count, const Shape& shape) {
    chunks_.clear();
    entries_ = 0;
    for (Index k = 0; k < pair_count; ++k) {
      const PairShape s = shape(k);
      first_[static_cast<std::size_t>(k)] = static_cast<Index>(chunks_.size());
      double pair_entries = 0;
      if (s.rows > 0) {  // otherwise Qij has no entry
        for (Index c = 0; c < s.cols; c += width) {
          const Index end = std::min(c + width, s.cols);
          const double rows = double(s.same ? s.rows - c : s.rows);
          chunks_.push_back({k, c, end, rows * double(end - c)});
          pair_entries += rows * double(end - c);
        }
      }
      pair_entries_[static_cast<std::size_t>(k)] = pair_entries;
      entries_ += pair_entries;
    }
    first_[static_cast<std::size_t>(pair_count)] = static_cast<Index>(chunks_.size());
    deal();
  }

  /// Whether the pairs are large enough to share out (parallel_entries_min).
  bool worth_sharing() const { return entries_ >= parallel_entries_min; }

  /// The thread that reduces pair k's first chunks: the one to build what they read.
  int owner(Index k) const { return owner_[static_cast<std::size_t>(k)]; }

  /// Reduces every chunk, `reduce_chunk(pair, c_begin, c_end, thread)` → its partial sum, by
  /// `run(count, task)`, which calls task(item, thread) for every item in [0, count) (on one
  /// thread or a ThreadPool's, whose lanes the plan's indices follow), and writes pair k's sum
  /// into sums[k].
  /// \returns false if `run` did (a reduction threw).
  template <typename Run, typename ReduceChunk, typename Sums>
  bool reduce(const Run& run, const ReduceChunk& reduce_chunk, Sums& sums) {
    auto task = [&](Index index, int thread) {
      const Index item = plan_.item(index);
      if (item < 0) return;
      const Chunk& c = chunks_[static_cast<std::size_t>(item)];
      partial_[static_cast<std::size_t>(item)].value = reduce_chunk(c.pair, c.begin, c.end, thread);
    };
    const bool ok = run(plan_.call_size(), task);
    for (std::size_t k = 0; k + 1 < first_.size(); ++k) {
      double sum = 0;
      for (Index s = first_[k]; s < first_[k + 1]; ++s)
        sum += partial_[static_cast<std::size_t>(s)].value;
      sums[static_cast<Index>(k)] = sum;
    }
    return ok;
  }

 private:
  struct Chunk {
    Index pair, begin, end;  // columns [begin, end) of the pair's Qij
    double entries;          // Q entries it reduces
  };

  static Index chunk_count(Index cols) { return (cols + width - 1) / width; }

  // The plan of the class comment: the chunks of the pairs, largest pair first and each in
  // column order, cut into T runs of even shares; a chunk goes to the run that holds its middle.
  void deal() {
    plan_.clear();
    for (std::size_t k = 0; k < pair_order_.size(); ++k) pair_order_[k] = Index(k);
    std::sort(pair_order_.begin(), pair_order_.end(), [&](Index a, Index b) {
      const double ea = pair_entries_[static_cast<std::size_t>(a)];
      const double eb = pair_entries_[static_cast<std::size_t>(b)];
      return ea != eb ? ea > eb : a < b;
    });
    const int threads = plan_.threads();
    const double share = entries_ / threads;
    double before = 0;  // entries of the chunks dealt so far
    for (const Index k : pair_order_) {
      const auto pair = static_cast<std::size_t>(k);
      for (Index c = first_[pair]; c < first_[pair + 1]; ++c) {
        const double entries = chunks_[static_cast<std::size_t>(c)].entries;
        const int thread =
            std::min(threads - 1, static_cast<int>((before + 0.5 * entries) / share));
        if (c == first_[pair]) owner_[pair] = thread;
        plan_.add(thread, c, entries);
        before += entries;
      }
    }
  }

  Index capacity_ = 0;                          // chunks of the pairs at their capacities
  std::vector<Chunk> chunks_;                   // pair by pair, in column order
  std::vector<CacheLineSlot<double>> partial_;  // by chunk
  std::vector<Index> first_;                    // pair k's chunks are [first_[k], first_[k + 1])
  std::vector<double> pair_entries_;            // Q entries of pair k
  std::vector<int> owner_;                      // the thread of pair k's first chunks
  std::vector<Index> pair_order_;               // scratch of deal()
  LanePlan plan_;
  double entries_ = 0;  // Q entries of all chunks
};

}  // namespace gpmpc::detail

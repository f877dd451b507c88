/// \file
/// The fixed split of the exact moments' pair reductions (10f,g) into chunks of columns of
/// Qij: the unit of work that a ThreadPool shares out (MomentEvaluatorTpl::set_thread_pool).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "gpmpc/fwd.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc::detail {

/// Every output pair's Qij cut into chunks of `width` columns, each reduced to a partial sum of
/// its own, and the partial sums of a pair added in column order. The cut depends on the
/// dictionary sizes only, never on the thread count, and so the pair sums are bitwise the
/// same on one thread or many: threads change who reduces a chunk, not what is added in which
/// order. The chunks are handed out longest first (the first columns of a Qii, with the most
/// rows below the diagonal, before the last), so that the last chunk to start is short.
/// Sized for the dictionaries' capacities; rebuild() and reduce() do not allocate.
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

  /// Storage for `pair_count` pairs whose Qij have at most the given column counts.
  template <typename MaxCols>
  PairChunks(Index pair_count, const MaxCols& max_cols) {
    Index chunks = 0;
    for (Index k = 0; k < pair_count; ++k) chunks += chunk_count(max_cols(k));
    chunks_.reserve(static_cast<std::size_t>(chunks));
    partial_.resize(static_cast<std::size_t>(chunks));
    first_.assign(static_cast<std::size_t>(pair_count) + 1, 0);
  }

  /// Cuts the pairs of the given shapes (`shape(k)`, k < pair_count), whose column counts fit
  /// those of construction.
  template <typename Shape>
  void rebuild(Index pair_count, const Shape& shape) {
    chunks_.clear();
    entries_ = 0;
    Index slot = 0;
    for (Index k = 0; k < pair_count; ++k) {
      const PairShape s = shape(k);
      first_[static_cast<std::size_t>(k)] = slot;
      if (s.rows == 0) continue;  // Qij has no entry
      for (Index c = 0; c < s.cols; c += width, ++slot) {
        const Index end = std::min(c + width, s.cols);
        const double rows = double(s.same ? s.rows - c : s.rows);
        chunks_.push_back({k, c, end, slot, rows * double(end - c)});
        entries_ += rows * double(end - c);
      }
    }
    first_[static_cast<std::size_t>(pair_count)] = slot;
    std::sort(chunks_.begin(), chunks_.end(), [](const Chunk& a, const Chunk& b) {
      return a.entries != b.entries ? a.entries > b.entries : a.slot < b.slot;
    });
  }

  /// Whether the pairs are large enough to share out (parallel_entries_min).
  bool worth_sharing() const { return entries_ >= parallel_entries_min; }

  /// Reduces every chunk, `reduce_chunk(pair, c_begin, c_end, thread)` → its partial sum, by
  /// `run(count, task)`, which calls task(item, thread) for every item in [0, count) (on one
  /// thread or a ThreadPool's), and writes pair k's sum into sums[k].
  /// \returns false if `run` did (a reduction threw).
  template <typename Run, typename ReduceChunk, typename Sums>
  bool reduce(const Run& run, const ReduceChunk& reduce_chunk, Sums& sums) {
    auto task = [&](Index item, int thread) {
      const Chunk& c = chunks_[static_cast<std::size_t>(item)];
      partial_[static_cast<std::size_t>(c.slot)].value =
          reduce_chunk(c.pair, c.begin, c.end, thread);
    };
    const bool ok = run(static_cast<Index>(chunks_.size()), task);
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
    Index slot;              // its partial sum's place: the pair's chunks in column order
    double entries;          // Q entries it reduces
  };

  static Index chunk_count(Index cols) { return (cols + width - 1) / width; }

  std::vector<Chunk> chunks_;                   // longest first
  std::vector<CacheLineSlot<double>> partial_;  // by slot
  std::vector<Index> first_;                    // pair k's slots are [first_[k], first_[k + 1])
  double entries_ = 0;                          // Q entries of all chunks
};

}  // namespace gpmpc::detail

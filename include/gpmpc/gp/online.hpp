/// \file
/// Online dictionary updates of a GP output: points added and removed one at a time with
/// rank-one updates of the Cholesky factor of K, O(m²) each, in storage fixed at setup
/// (docs/online.md).
#pragma once

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "gpmpc/gp/gp_model.hpp"

namespace gpmpc {

/// Outcome of OnlineGpOutput::add() and remove(). On every status but success the output is
/// left exactly (bitwise) as it was.
enum class OnlineStatus {
  success,                ///< The dictionary was changed and every derived quantity follows.
  dictionary_full,        ///< add(): the dictionary already holds capacity() points.
  sample_not_finite,      ///< add(): the input or the target has a NaN or Inf entry.
  not_positive_definite,  ///< add(): the new pivot of K's Cholesky factor would be too small
                          ///< (OnlineSettings::min_pivot): the point (nearly) repeats a
                          ///< dictionary point and σv is too small to keep K positive definite.
  index_out_of_range,     ///< remove(): there is no dictionary point of that index.
};

/// The enumerator's name, e.g. "dictionary_full".
inline const char* to_string(OnlineStatus s) {
  switch (s) {
    case OnlineStatus::success:
      return "success";
    case OnlineStatus::dictionary_full:
      return "dictionary_full";
    case OnlineStatus::sample_not_finite:
      return "sample_not_finite";
    case OnlineStatus::not_positive_definite:
      return "not_positive_definite";
    case OnlineStatus::index_out_of_range:
      return "index_out_of_range";
  }
  return "unknown";
}

/// Settings of OnlineGpOutput, fixed at construction.
struct OnlineSettings {
  /// The most dictionary points the output can hold: every buffer is sized for it once.
  Index capacity = 200;
  /// add() refuses a point whose squared pivot s = σg² + σv² − kᵀK⁻¹k (the Schur complement
  /// of K in the enlarged Gram matrix, the latent posterior variance at the point plus σv²)
  /// is below min_pivot · (σg² + σv²). In exact arithmetic s ≥ σv²; the bound matters for a
  /// point that repeats a dictionary point when σv is (near) zero.
  double min_pivot = 1e-10;
};

/// One scalar GP output (GpOutputTpl's posterior, eq. (5), of z = m + s·g) whose dictionary
/// changes while it is used: add() appends a point, remove() deletes one, each in O(m²) for a
/// dictionary of m points and without allocation. The kernel hyperparameters and the output
/// scaling stay those of the output it was made from.
///
/// Kept consistent after every update, all of size m (normalised units of g):
/// the dictionary X (m × D, one point per row, in the order of insertion; remove() shifts the
/// later points up by one), the targets Z, the lower Cholesky factor L of K = LLᵀ (updated by
/// appending a row, or downdated by deleting a row and column and a rank-one update of the
/// trailing block), K⁻¹ and β = K⁻¹Z (block-inverse updates of both). These are what the
/// posterior and the moment evaluator use (the exact moments' Wi = K⁻¹ − ββᵀ of (10b) is
/// O(m²) from them, in whatever layout the evaluator keeps). to_gp_output() hands them to a
/// GpOutput without refactorising it.
///
/// Storage is sized for OnlineSettings::capacity at construction; add(), remove() and the
/// evaluation functions never allocate and never throw. Not thread-safe.
class OnlineGpOutput {
 public:
  /// Starts from the dictionary and factorisation of `start` (possibly empty: the prior).
  /// \throws std::invalid_argument if `start` is sparse (its inducing posterior summarises
  ///         the rows it was fitted to, which a point update cannot revise: refit it), if
  ///         settings.capacity < max(1, start.size()), or min_pivot is not finite and ≥ 0.
  OnlineGpOutput(const GpOutput& start, const OnlineSettings& settings)
      : settings_(settings), hyper_(start.hyperparameters()), scaling_(start.scaling()) {
    if (start.sparse())
      throw std::invalid_argument(
          "a sparse (inducing-point) output is not updated online; refit it with the new data");
    if (settings.capacity < std::max<Index>(1, start.size()))
      throw std::invalid_argument("OnlineSettings::capacity is " +
                                  std::to_string(settings.capacity) + " but the output has " +
                                  std::to_string(start.size()) + " points (at least 1 needed)");
    if (!(std::isfinite(settings.min_pivot) && settings.min_pivot >= 0))
      throw std::invalid_argument("OnlineSettings::min_pivot must be finite and >= 0");
    const Index c = settings.capacity, d = start.input_dim();
    inputs_.setZero(c, d);
    targets_.setZero(c);
    chol_.setZero(c, c);
    gram_inverse_.setZero(c, c);
    beta_.setZero(c);
    solve_.setZero(c);
    back_solve_.setZero(c);
    size_ = start.size();
    inputs_.topRows(size_) = start.inputs();
    targets_.head(size_) = start.targets();
    chol_.topLeftCorner(size_, size_) = start.cholesky_lower();
    gram_inverse_.topLeftCorner(size_, size_) = start.gram_inverse();
    beta_.head(size_) = start.beta();
  }

  Index size() const { return size_; }                          ///< m, the dictionary size.
  Index capacity() const { return settings_.capacity; }         ///< The largest m.
  Index input_dim() const { return hyper_.input_dim(); }        ///< D.
  const OnlineSettings& settings() const { return settings_; }  ///< As constructed.
  /// The kernel hyperparameters of g (normalised units), fixed.
  const SeArdHyperparameters& hyperparameters() const { return hyper_; }
  const OutputScaling& scaling() const { return scaling_; }  ///< m and s of z = m + s·g.

  /// m × D dictionary points, one per row, in the order of insertion.
  Eigen::Ref<const RowMatrixX<double>> inputs() const { return inputs_.topRows(size_); }
  /// m targets Zτ of g (normalised: (yτ − m)/s).
  Eigen::Ref<const VectorXd> targets() const { return targets_.head(size_); }
  /// L, m × m lower triangular (zero above the diagonal), with K = LLᵀ.
  Eigen::Ref<const MatrixXd> cholesky_lower() const { return chol_.topLeftCorner(size_, size_); }
  /// β = K⁻¹Z, size m.
  Eigen::Ref<const VectorXd> beta() const { return beta_.head(size_); }
  /// K⁻¹, m × m. The updates keep its lower triangle; the first call after an update copies
  /// it onto the upper one (O(m²/2), no allocation), so K⁻¹ is exactly symmetric.
  Eigen::Ref<const MatrixXd> gram_inverse() const {
    mirror_gram_inverse();
    return gram_inverse_.topLeftCorner(size_, size_);
  }

  /// Appends the point w with a measurement y of z (in the units of z: its target is
  /// (y − m)/s). O(m² + mD): with l = L⁻¹k(w), s = σg² + σv² − lᵀl, u = L⁻ᵀl = K⁻¹k(w) and the
  /// prediction error r = (y − m)/s − k(w)ᵀβ, L gains the row lᵀ and the pivot √s, K⁻¹ the
  /// blocks of the bordered inverse, β becomes [β − u r/s; r/s]. Does not allocate.
  /// \param w  size D.
  /// \param y  the measurement of z at w.
  /// \returns success, or why the point was refused (the output is then unchanged).
  template <typename Derived>
  OnlineStatus add(const Eigen::MatrixBase<Derived>& w, double y) {
    eigen_assert(w.size() == input_dim() && "OnlineGpOutput::add: wrong input dimension");
    if (size_ == capacity()) return OnlineStatus::dictionary_full;
    if (!w.allFinite() || !std::isfinite(y)) return OnlineStatus::sample_not_finite;
    const Index n = size_;
    for (Index t = 0; t < n; ++t) solve_[t] = se_ard_kernel(hyper_, w, inputs_.row(t));
    const double predicted = solve_.head(n).dot(beta_.head(n));  // k(w)ᵀβ
    forward_solve(solve_, n);                                    // l = L⁻¹k
    const double prior = hyper_.signal_variance() + hyper_.noise_variance();
    const double pivot = prior - solve_.head(n).squaredNorm();  // s = κ(w, w) + σv² − lᵀl
    if (!(pivot > settings_.min_pivot * prior) || !std::isfinite(pivot))
      return OnlineStatus::not_positive_definite;
    const double target = (y - scaling_.prior_mean) / scaling_.output_scale;
    if (!std::isfinite(target)) return OnlineStatus::sample_not_finite;

    back_solve_.head(n) = solve_.head(n);
    backward_solve(back_solve_, n);  // u = L⁻ᵀl = K⁻¹k
    inputs_.row(n) = w.transpose();
    targets_[n] = target;
    chol_.row(n).head(n) = solve_.head(n).transpose();
    chol_(n, n) = std::sqrt(pivot);
    // Bordered inverse: K'⁻¹ = [K⁻¹ + uuᵀ/s, −u/s; −uᵀ/s, 1/s], its lower triangle column by
    // column (axpys).
    const double inv_pivot = 1.0 / pivot;
    const auto u = back_solve_.head(n);
    for (Index c = 0; c < n; ++c)
      gram_inverse_.col(c).segment(c, n - c) += (u[c] * inv_pivot) * u.segment(c, n - c);
    gram_inverse_.row(n).head(n) = -inv_pivot * u.transpose();
    gram_inverse_(n, n) = inv_pivot;
    upper_mirrored_ = false;
    const double weight = (target - predicted) * inv_pivot;  // r/s
    beta_.head(n) -= weight * u;
    beta_[n] = weight;
    size_ = n + 1;
    return OnlineStatus::success;
  }

  /// Deletes dictionary point `index` (0-based; the later points move up by one). O(m²): the
  /// row and column of L are deleted and the trailing block takes a rank-one update with the
  /// deleted column; K⁻¹ becomes A − bbᵀ/c (A, b, c: K⁻¹ without, off and on the deleted
  /// diagonal) and β becomes β₋ − b βindex/c. Does not allocate.
  /// \returns success, or index_out_of_range (the output is then unchanged).
  OnlineStatus remove(Index index) {
    if (index < 0 || index >= size_) return OnlineStatus::index_out_of_range;
    const Index n = size_, trailing = n - 1 - index;
    solve_.head(trailing) = chol_.col(index).segment(index + 1, trailing);
    for (Index r = 0, k = 0; r < n; ++r)
      if (r != index)
        back_solve_[k++] = r < index ? gram_inverse_(index, r) : gram_inverse_(r, index);
    const double corner = gram_inverse_(index, index), removed_beta = beta_[index];

    delete_row_and_column(chol_, index, n);
    delete_row_and_column(gram_inverse_, index, n);
    const Index dim = input_dim();  // rows of the row-major dictionary are contiguous
    std::copy(inputs_.data() + (index + 1) * dim, inputs_.data() + n * dim,
              inputs_.data() + index * dim);
    std::copy(targets_.data() + index + 1, targets_.data() + n, targets_.data() + index);
    std::copy(beta_.data() + index + 1, beta_.data() + n, beta_.data() + index);
    inputs_.row(n - 1).setZero();
    targets_[n - 1] = 0;
    beta_[n - 1] = 0;
    rank_one_update(index, trailing);
    const auto b = back_solve_.head(n - 1);
    for (Index c = 0; c + 1 < n; ++c)
      gram_inverse_.col(c).segment(c, n - 1 - c) -= (b[c] / corner) * b.segment(c, n - 1 - c);
    upper_mirrored_ = false;
    beta_.head(n - 1) -= (removed_beta / corner) * b;
    size_ = n - 1;
    return OnlineStatus::success;
  }

  /// Posterior mean of z at w, m + s·k(w)ᵀβ (as GpOutput::mean). Does not allocate.
  template <typename Derived>
  double mean(const Eigen::MatrixBase<Derived>& w) const {
    eigen_assert(w.size() == input_dim() && "OnlineGpOutput::mean: wrong input dimension");
    double g = 0;
    for (Index t = 0; t < size_; ++t) g += beta_[t] * se_ard_kernel(hyper_, w, inputs_.row(t));
    return scaling_.prior_mean + scaling_.output_scale * g;
  }

  /// Posterior variance of z at w, s²(σg² − k(w)ᵀK⁻¹k(w)) clamped at 0 (+ s²σv² with
  /// Noise::include), as GpOutput::variance. `work` is scratch of size ≥ m. Does not allocate.
  template <typename Derived>
  double variance(const Eigen::MatrixBase<Derived>& w, Noise noise,
                  Eigen::Ref<VectorXd> work) const {
    eigen_assert(w.size() == input_dim() && "OnlineGpOutput::variance: wrong input dimension");
    eigen_assert(work.size() >= size_ && "OnlineGpOutput::variance: work is too small");
    for (Index t = 0; t < size_; ++t) work[t] = se_ard_kernel(hyper_, w, inputs_.row(t));
    forward_solve_with(chol_, work, size_);
    double var = hyper_.signal_variance() - work.head(size_).squaredNorm();
    if (var < 0) var = 0;
    if (noise == Noise::include) var += hyper_.noise_variance();
    return scaling_.output_scale * scaling_.output_scale * var;
  }

  /// The current posterior as a GpOutput (for MomentEvaluator, model files, ...), made of the
  /// quantities kept here, without refactorising K. Allocates: not for real-time loops.
  GpOutput to_gp_output() const {
    GpOutput out;
    out.hyper_ = hyper_;
    out.scaling_ = scaling_;
    out.inputs_ = inputs();
    out.targets_ = targets();
    out.chol_lower_ = cholesky_lower();
    out.beta_ = beta();
    out.gram_inverse_ = gram_inverse();
    out.size_ = size_;
    return out;
  }

  /// Writes the current posterior into output `output` of `model` in place and advances
  /// model.revision(), so that every MomentEvaluator and Propagator of `model` (and so LpvMpc
  /// and NmpcController on a GpSystem holding it) uses it from its next evaluation on. O(m²)
  /// copies; does not allocate and does not throw. `model` should have been reserved for
  /// this output's capacity (GpModel::reserve(capacity()) at setup), and have this output's
  /// input dimension.
  /// \returns success; index_out_of_range if `model` has no output `output`; dictionary_full
  ///          if that output's capacity is below size() (the model is then unchanged).
  OnlineStatus copy_to(GpModel& model, Index output) const {
    if (output < 0 || output >= model.output_dim()) return OnlineStatus::index_out_of_range;
    GpOutput& out = model.outputs_[static_cast<std::size_t>(output)];
    eigen_assert(out.input_dim() == input_dim() && "OnlineGpOutput::copy_to: input dimension");
    if (out.capacity() < size_) return OnlineStatus::dictionary_full;
    mirror_gram_inverse();
    out.overwrite(hyper_, scaling_, size_, inputs_, targets_, beta_, chol_, gram_inverse_);
    ++model.revision_;
    return OnlineStatus::success;
  }

 private:
  friend class BudgetedGpOutput;  // reads the diagonal of K⁻¹ without the mirror

  // The upper triangle of K⁻¹ from its lower one, once after each update.
  void mirror_gram_inverse() const {
    if (upper_mirrored_) return;
    for (Index c = 1; c < size_; ++c)
      for (Index r = 0; r < c; ++r) gram_inverse_(r, c) = gram_inverse_(c, r);
    upper_mirrored_ = true;
  }

  // y ← L⁻¹y over the first n entries, L = the leading n × n block of `chol`.
  template <typename Vec>
  static void forward_solve_with(const MatrixXd& chol, Vec& y, Index n) {
    auto head = y.head(n);
    chol.topLeftCorner(n, n).triangularView<Eigen::Lower>().solveInPlace(head);
  }
  void forward_solve(VectorXd& y, Index n) const { forward_solve_with(chol_, y, n); }
  // y ← L⁻ᵀy over the first n entries.
  void backward_solve(VectorXd& y, Index n) const {
    auto head = y.head(n);
    chol_.topLeftCorner(n, n).triangularView<Eigen::Lower>().transpose().solveInPlace(head);
  }

  // Deletes row and column `index` of the lower triangle of the leading n × n block of `m`
  // (column-major), moving the later rows up and the later columns left, one contiguous
  // segment per column; the freed last row and column are zeroed. The entries above the
  // diagonal are not moved (zero in L, mirrored on demand in K⁻¹).
  static void delete_row_and_column(MatrixXd& m, Index index, Index n) {
    for (Index c = 0; c < n; ++c) {
      if (c == index) continue;
      const double* from = m.col(c).data();
      double* to = m.col(c < index ? c : c - 1).data();
      if (c < index) {  // rows below `index` move up by one (a forward copy: safe in place)
        std::copy(from + index + 1, from + n, to + index);
      } else {  // the column's lower part (rows c.. > index) moves left and up by one
        std::copy(from + c, from + n, to + c - 1);
      }
    }
    m.col(n - 1).head(n).setZero();
    m.row(n - 1).head(n).setZero();
  }

  // L₃₃ ← chol(L₃₃L₃₃ᵀ + xxᵀ) for the trailing block of `size` rows from `first`, with x in
  // solve_ (overwritten): the standard rank-one Cholesky update, one rotation per column.
  void rank_one_update(Index first, Index size) {
    for (Index k = 0; k < size; ++k) {
      const Index kk = first + k, len = size - k - 1;
      const double a = chol_(kk, kk), xk = solve_[k];
      const double r = std::hypot(a, xk), c = r / a, s = xk / a, inv_c = a / r;
      chol_(kk, kk) = r;
      auto l = chol_.col(kk).segment(kk + 1, len);
      auto x = solve_.segment(k + 1, len);
      l = inv_c * (l + s * x);
      x = c * x - s * l;
    }
  }

  OnlineSettings settings_;
  SeArdHyperparameters hyper_;
  OutputScaling scaling_;
  Index size_ = 0;
  RowMatrixX<double> inputs_;  // capacity × D; the first size_ rows are the dictionary
  VectorXd targets_;           // capacity
  MatrixXd chol_;              // capacity × capacity; L in the leading block, zero elsewhere
  // capacity × capacity; K⁻¹ in the leading block, kept in its lower triangle by the updates
  // and copied onto the upper one on demand (mirror_gram_inverse()).
  mutable MatrixXd gram_inverse_;
  mutable bool upper_mirrored_ = true;
  VectorXd beta_;                // capacity
  VectorXd solve_, back_solve_;  // scratch of size capacity (l, u, deleted column)
};

/// nz OnlineGpOutputs on a common input: an online GpModel. Each output keeps its own
/// dictionary (updated independently, e.g. only where a residual component was measured).
class OnlineGpModel {
 public:
  /// One OnlineGpOutput per output of `start`, all with `settings`.
  /// \throws std::invalid_argument as OnlineGpOutput's constructor, naming the output.
  OnlineGpModel(const GpModel& start, const OnlineSettings& settings) {
    if (start.output_dim() == 0)
      throw std::invalid_argument("a GP model needs at least one output");
    outputs_.reserve(static_cast<std::size_t>(start.output_dim()));
    for (Index i = 0; i < start.output_dim(); ++i) {
      try {
        outputs_.emplace_back(start.output(i), settings);
      } catch (const std::invalid_argument& e) {
        throw std::invalid_argument("output " + std::to_string(i) + ": " + e.what());
      }
    }
  }

  Index input_dim() const { return outputs_[0].input_dim(); }               ///< D.
  Index output_dim() const { return static_cast<Index>(outputs_.size()); }  ///< nz.
  /// Output i (0 ≤ i < nz).
  const OnlineGpOutput& output(Index i) const { return outputs_[static_cast<std::size_t>(i)]; }
  /// Output i, to add() or remove() points.
  OnlineGpOutput& output(Index i) { return outputs_[static_cast<std::size_t>(i)]; }

  /// The current posterior as a GpModel (OnlineGpOutput::to_gp_output()). Allocates.
  GpModel to_gp_model() const {
    std::vector<GpOutput> outs;
    outs.reserve(outputs_.size());
    for (const auto& o : outputs_) outs.push_back(o.to_gp_output());
    return GpModel(std::move(outs));
  }

  /// OnlineGpOutput::copy_to(model, i) for every output i, in place, one revision each.
  /// \returns success, or the first failure's status (the outputs before it are written).
  OnlineStatus copy_to(GpModel& model) const {
    if (model.output_dim() != output_dim()) return OnlineStatus::index_out_of_range;
    for (Index i = 0; i < output_dim(); ++i) {
      const OnlineStatus s = output(i).copy_to(model, i);
      if (s != OnlineStatus::success) return s;
    }
    return OnlineStatus::success;
  }

 private:
  std::vector<OnlineGpOutput> outputs_;
};

/// Settings of BudgetedGpOutput, fixed at construction. The thresholds are scale-free: the
/// variance one is a fraction of the prior variance, the error ones are in predictive
/// standard deviations.
struct BudgetSettings {
  /// The most dictionary points kept (the budget).
  Index budget = 100;
  /// A sample is informative if the latent posterior variance at its input exceeds
  /// variance_threshold · s²σg² (a fraction of the prior variance: the region is not yet
  /// covered) ...
  double variance_threshold = 0.01;
  /// ... or if its standardised prediction error e = |y − μz(w)| / σy(w) exceeds
  /// error_threshold (the dictionary covers the region but predicts it wrongly), with
  /// σy² = s²(σg²(w) + σv²) the predictive variance of a measurement. +∞ turns it off.
  double error_threshold = 2.0;
  /// A sample with e > outlier_threshold (k) is rejected as an outlier. +∞ turns it off.
  double outlier_threshold = 6.0;
  /// As OnlineSettings::min_pivot.
  double min_pivot = 1e-10;
};

/// Outcome of BudgetedGpOutput::offer(). On every status but admitted the output is
/// unchanged.
enum class SampleStatus {
  admitted,               ///< Added (and, on a full dictionary, the least useful point left).
  not_informative,        ///< Neither the variance nor the error criterion was met.
  not_finite,             ///< The input or the measurement has a NaN or Inf entry.
  outlier,                ///< |y − μz(w)| > outlier_threshold · σy(w).
  not_positive_definite,  ///< OnlineGpOutput::add() refused the point (a repeated input).
};

/// The enumerator's name, e.g. "outlier".
inline const char* to_string(SampleStatus s) {
  switch (s) {
    case SampleStatus::admitted:
      return "admitted";
    case SampleStatus::not_informative:
      return "not_informative";
    case SampleStatus::not_finite:
      return "not_finite";
    case SampleStatus::outlier:
      return "outlier";
    case SampleStatus::not_positive_definite:
      return "not_positive_definite";
  }
  return "unknown";
}

/// How many samples BudgetedGpOutput::offer() saw and what became of them:
/// offered = admitted + not_informative + not_finite + outliers + refused.
struct SampleCounters {
  long offered = 0;          ///< Every call of offer().
  long admitted = 0;         ///< SampleStatus::admitted.
  long evicted = 0;          ///< Points removed to keep the budget (≤ admitted).
  long not_informative = 0;  ///< SampleStatus::not_informative.
  long not_finite = 0;       ///< SampleStatus::not_finite.
  long outliers = 0;         ///< SampleStatus::outlier.
  long refused = 0;          ///< SampleStatus::not_positive_definite.
};

/// An OnlineGpOutput under a budget of dictionary points with an admission policy, for
/// learning from a stream of measurements (docs/online.md):
/// - a sample (w, y) with a NaN or Inf is rejected (not_finite);
/// - one whose standardised error e = |y − μz(w)|/σy(w) exceeds outlier_threshold is rejected
///   (outlier): a measurement fault must not teach the model;
/// - it enters only if informative: latent variance at w above variance_threshold · s²σg², or
///   e above error_threshold;
/// - when the budget is then exceeded, the least useful of the older points leaves: the one
///   with the largest [K⁻¹]ττ, i.e. the smallest leave-one-out predictive variance
///   1/[K⁻¹]ττ = σ²₋τ(xτ) + σv² (Rasmussen & Williams eq. (5.12)): the point the rest of the
///   dictionary, the new sample included, already predicts most confidently. Ties go to the
///   oldest. Evaluating it takes O(m).
/// The sample is added before a point leaves (the storage holds budget + 1 points), so a
/// refused addition loses nothing. offer() is O(m² + mD), never allocates, never throws.
class BudgetedGpOutput {
 public:
  /// Starts from `start` (possibly empty).
  /// \throws std::invalid_argument if budget < max(1, start.size()), variance_threshold is not
  ///         in [0, 1], error_threshold or outlier_threshold is NaN or < 0, or min_pivot is
  ///         not finite and ≥ 0.
  BudgetedGpOutput(const GpOutput& start, const BudgetSettings& settings)
      : settings_(validated(settings, start.size())),
        output_(start, OnlineSettings{settings.budget + 1, settings.min_pivot}),
        work_(VectorXd::Zero(settings.budget + 1)) {}

  /// Offers the sample (w, y), y a measurement of z at w (size D). Does not allocate.
  /// \returns admitted, or why the sample was not taken (the output is then unchanged).
  template <typename Derived>
  SampleStatus offer(const Eigen::MatrixBase<Derived>& w, double y) {
    ++counters_.offered;
    const Outcome outcome = judge(w, y);
    if (outcome.evicted) ++counters_.evicted;
    return count(outcome.status);
  }

  /// As offer(), for a sample this output was offered before and which is judged again, e.g.
  /// after its hyperparameters changed (TransitionLearner's re-training): the counters, which
  /// count what the stream offered, stay as they are.
  template <typename Derived>
  SampleStatus reoffer(const Eigen::MatrixBase<Derived>& w, double y) {
    return judge(w, y).status;
  }

  /// Exchanges the learned output (dictionary, factorisation, hyperparameters, scaling) with
  /// `other`'s; each keeps its own settings and counters. This is how a re-trained output,
  /// built elsewhere, takes over between control steps: O(1), the storage is exchanged, never
  /// allocates. Both must have the same budget (the storage sizes travel with the outputs).
  void swap_output(BudgetedGpOutput& other) noexcept {
    eigen_assert(settings_.budget == other.settings_.budget &&
                 "BudgetedGpOutput::swap_output: the budgets differ");
    std::swap(output_, other.output_);
  }

  /// The index (0-based) of the point the eviction criterion picks among the current ones:
  /// the largest [K⁻¹]ττ, the oldest on a tie; −1 if the dictionary is empty.
  Index least_useful() const { return least_useful(output_.size()); }

  const OnlineGpOutput& output() const { return output_; }      ///< The learned output.
  const SampleCounters& counters() const { return counters_; }  ///< Since construction.
  const BudgetSettings& settings() const { return settings_; }  ///< As constructed.

 private:
  static const BudgetSettings& validated(const BudgetSettings& s, Index start_size) {
    if (s.budget < std::max<Index>(1, start_size))
      throw std::invalid_argument("BudgetSettings::budget is " + std::to_string(s.budget) +
                                  " but the output has " + std::to_string(start_size) +
                                  " points (at least 1 needed)");
    if (!(s.variance_threshold >= 0 && s.variance_threshold <= 1))
      throw std::invalid_argument("BudgetSettings::variance_threshold must be in [0, 1]");
    if (!(s.error_threshold >= 0))
      throw std::invalid_argument("BudgetSettings::error_threshold must be >= 0");
    if (!(s.outlier_threshold >= 0))
      throw std::invalid_argument("BudgetSettings::outlier_threshold must be >= 0");
    return s;
  }

  struct Outcome {
    SampleStatus status;
    bool evicted = false;  // a point left to keep the budget
  };

  // The admission policy of the class comment, without counting.
  template <typename Derived>
  Outcome judge(const Eigen::MatrixBase<Derived>& w, double y) {
    if (!w.allFinite() || !std::isfinite(y)) return {SampleStatus::not_finite};
    const double s = output_.scaling().output_scale;
    const double latent = output_.variance(w, Noise::exclude, work_);
    const double predictive = latent + s * s * output_.hyperparameters().noise_variance();
    const double error = std::abs(y - output_.mean(w)) / std::sqrt(predictive);
    if (error > settings_.outlier_threshold) return {SampleStatus::outlier};
    const double prior = s * s * output_.hyperparameters().signal_variance();
    if (!(latent > settings_.variance_threshold * prior) && !(error > settings_.error_threshold))
      return {SampleStatus::not_informative};
    if (output_.add(w, y) != OnlineStatus::success) return {SampleStatus::not_positive_definite};
    if (output_.size() <= settings_.budget) return {SampleStatus::admitted};
    output_.remove(least_useful(output_.size() - 1));
    return {SampleStatus::admitted, true};
  }

  // argmax over the first n points of [K⁻¹]ττ (the first on a tie); −1 for n = 0.
  Index least_useful(Index n) const {
    const MatrixXd& inverse = output_.gram_inverse_;  // the diagonal: current without the mirror
    Index best = n > 0 ? 0 : -1;
    for (Index t = 1; t < n; ++t)
      if (inverse(t, t) > inverse(best, best)) best = t;
    return best;
  }

  SampleStatus count(SampleStatus status) {
    switch (status) {
      case SampleStatus::admitted:
        ++counters_.admitted;
        break;
      case SampleStatus::not_informative:
        ++counters_.not_informative;
        break;
      case SampleStatus::not_finite:
        ++counters_.not_finite;
        break;
      case SampleStatus::outlier:
        ++counters_.outliers;
        break;
      case SampleStatus::not_positive_definite:
        ++counters_.refused;
        break;
    }
    return status;
  }

  BudgetSettings settings_;
  OnlineGpOutput output_;  // capacity budget + 1: the sample enters before a point leaves
  SampleCounters counters_;
  VectorXd work_;  // L⁻¹k(w), budget + 1
};

}  // namespace gpmpc

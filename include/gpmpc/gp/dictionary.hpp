/// \file
/// Sparse dictionary by greedy maximum posterior variance (paper §5.1.3), grown until its
/// posterior mean is as accurate as the GP on every point (docs/fitting.md).
#pragma once

#include <cstdint>
#include <vector>

#include "gpmpc/gp/se_ard_kernel.hpp"

namespace gpmpc {

/// Settings of select_dictionary(). The dictionary grows one point at a time and stops at the
/// first size at which both stop conditions hold, or at a limit (every point, max_size,
/// time_budget).
struct DictionarySettings {
  /// Accuracy condition: over the reference's points left out of the dictionary, the mean
  /// squared gap between the dictionary GP's mean and the reference's (the GP on every
  /// point) is at most accuracy_tolerance × the reference's mean latent variance there. Under
  /// the GP model the dictionary GP's expected squared error is the reference's plus that gap,
  /// so it is then at most (1 + accuracy_tolerance) times the reference's. 0: never holds
  /// (every point, up to the limits); infinity: always holds.
  double accuracy_tolerance = 0.25;
  /// Variance condition: the largest latent posterior variance over the points, given the
  /// dictionary, is at most variance_threshold · σg² (a fraction of the prior variance). It
  /// keeps the model's variance at the data small where the accuracy condition, which reads
  /// the mean only, would allow a dictionary that knows nothing (targets that are all zero).
  /// 1: always holds; 0: never holds (every point, up to the limits).
  double variance_threshold = 1e-2;
  Index max_size = 2000;  ///< Never choose more points than this.
  /// Stop choosing after this many seconds of the greedy selection, counted once the
  /// reference is computed (a guard for large data; the reference's cost is bounded by
  /// reference_size instead).
  double time_budget = 60;
  /// The reference conditions on at most this many points: all of them if there are no more,
  /// else a seeded random subset. Its cost is O(reference_size³).
  Index reference_size = 2000;
  std::uint64_t seed = 1;  ///< Seed of the reference's subset.
};

/// Why select_dictionary() stopped.
enum class DictionaryStop {
  conditions,   ///< Both stop conditions held.
  all_points,   ///< Every point is in the dictionary.
  max_size,     ///< At max_size points, before the conditions held.
  time_budget,  ///< Out of time_budget, before the conditions held.
  /// No dictionary: a sparse GP, whose inducing inputs condition on every row (FitSettings::
  /// sparse).
  inducing_points,
};

/// "conditions", "all_points", "max_size", "time_budget" or "inducing_points".
const char* to_string(DictionaryStop stop);

/// What select_dictionary() chose, and how far the chosen GP's mean is from the reference's.
struct DictionarySelection {
  std::vector<Index> points;  ///< Chosen rows of the inputs, in the order chosen.
  DictionaryStop stop = DictionaryStop::all_points;  ///< The rule that ended the selection.
  /// Root mean square, over the reference's points left out of the dictionary, of the
  /// dictionary GP's mean minus the reference's (0 if none is left out).
  double gap_rms = 0;
  /// Square root of the reference's mean latent variance at those points (0 if none).
  double reference_std = 0;
  Index reference_size = 0;     ///< Points the reference conditions on.
  Index left_out = 0;           ///< Reference points outside the dictionary (the gap's sample).
  double largest_variance = 0;  ///< Largest latent posterior variance over the points.
};

/// Greedily chooses rows of `inputs` (N × D, distinct): each step takes the point with the
/// largest latent posterior variance σ²(x) = σg² − kₛ(x)ᵀ(Kₛ + σv²I)⁻¹kₛ(x) given the chosen
/// set S, until the stop conditions of `settings` hold for the GP on S with `targets` (N),
/// zero prior mean and noise σv² on every point. O(N · size² + reference_size³) time,
/// O(N · size + reference_size²) memory (an incremental pivoted Cholesky factorisation; the
/// reference's Cholesky factorisation and inverse).
/// \throws std::invalid_argument on sizes that disagree, non-finite data or bad settings.
DictionarySelection select_dictionary(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                      const Eigen::Ref<const VectorXd>& targets,
                                      const SeArdHyperparameters& hyper,
                                      const DictionarySettings& settings = {});

/// Latent posterior variance at each row of `points` given a GP whose dictionary is
/// `dictionary` (rows), with the noise σv² on the dictionary's Gram matrix.
VectorXd posterior_variance_given(const Eigen::Ref<const RowMatrixX<double>>& dictionary,
                                  const SeArdHyperparameters& hyper,
                                  const Eigen::Ref<const RowMatrixX<double>>& points);

}  // namespace gpmpc

/// \file
/// Sparse dictionary by greedy maximum posterior variance (paper §5.1.3).
#pragma once

#include <vector>

#include "gpmpc/gp/se_ard_kernel.hpp"

namespace gpmpc {

/// Settings of select_dictionary().
struct DictionarySettings {
  /// Stop when the largest latent posterior variance over the data, given the points chosen so
  /// far, is below variance_threshold · σg² (a fraction of the prior variance).
  double variance_threshold = 1e-2;
  Index max_size = 500;  ///< Never choose more points than this.
};

/// Greedily chooses rows of `inputs` (N × D): each step takes the point with the largest
/// latent posterior variance σ²(x) = σg² − kₛ(x)ᵀ(Kₛ + σv²I)⁻¹kₛ(x) given the chosen set S.
/// Returns the chosen row indices in the order chosen. O(N · size²) time, O(N · size) memory
/// (an incremental pivoted Cholesky factorisation).
std::vector<Index> select_dictionary(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                     const SeArdHyperparameters& hyper,
                                     const DictionarySettings& settings = {});

/// Latent posterior variance at each row of `points` given a GP whose dictionary is
/// `dictionary` (rows), with the noise σv² on the dictionary's Gram matrix.
VectorXd posterior_variance_given(const Eigen::Ref<const RowMatrixX<double>>& dictionary,
                                  const SeArdHyperparameters& hyper,
                                  const Eigen::Ref<const RowMatrixX<double>>& points);

}  // namespace gpmpc

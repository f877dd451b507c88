/// \file
/// From data to a GP model: train the hyperparameters, then pick the dictionary.
#pragma once

#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/gp/training.hpp"

namespace gpmpc {

/// Options of fit_model(): training options, dictionary options, applied to every output.
struct FitOptions {
  TrainingOptions training;
  DictionaryOptions dictionary;
};

/// One output: hyperparameters by marginal likelihood (4), then a dictionary chosen by maximum
/// posterior variance; the returned posterior conditions on the dictionary points only.
GpOutput fit_output(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                    const Eigen::Ref<const VectorXd>& targets, const FitOptions& options = {});

/// Every column of `targets` (N × nz) becomes one output, each with its own dictionary.
GpModel fit_model(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                  const Eigen::Ref<const MatrixXd>& targets, const FitOptions& options = {});

}  // namespace gpmpc

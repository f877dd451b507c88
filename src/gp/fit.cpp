// From data to a GP model: hyperparameters by marginal likelihood, then a sparse dictionary.
#include "gpmpc/gp/fit.hpp"

#include <stdexcept>
#include <string>

namespace gpmpc {

GpOutput fit_output(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                    const Eigen::Ref<const VectorXd>& targets, const FitOptions& options) {
  const TrainingResult trained = train_hyperparameters(inputs, targets, options.training);
  const std::vector<Index> rows =
      select_dictionary(inputs, trained.hyperparameters, options.dictionary);
  RowMatrixX<double> dictionary(static_cast<Index>(rows.size()), inputs.cols());
  VectorXd dictionary_targets(dictionary.rows());
  for (Index k = 0; k < dictionary.rows(); ++k) {
    dictionary.row(k) = inputs.row(rows[std::size_t(k)]);
    dictionary_targets[k] = targets[rows[std::size_t(k)]];
  }
  return GpOutput(trained.hyperparameters, std::move(dictionary), std::move(dictionary_targets));
}

GpModel fit_model(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                  const Eigen::Ref<const MatrixXd>& targets, const FitOptions& options) {
  if (targets.rows() != inputs.rows())
    throw std::invalid_argument("inputs has " + std::to_string(inputs.rows()) +
                                " rows but targets has " + std::to_string(targets.rows()));
  std::vector<GpOutput> outputs;
  for (Index i = 0; i < targets.cols(); ++i) {
    try {
      outputs.push_back(fit_output(inputs, targets.col(i), options));
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("output " + std::to_string(i) + ": " + e.what());
    } catch (const std::runtime_error& e) {
      throw std::runtime_error("output " + std::to_string(i) + ": " + e.what());
    }
  }
  return GpModel(std::move(outputs));
}

}  // namespace gpmpc

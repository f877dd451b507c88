// From data to a GP model: hyperparameters by marginal likelihood, then a sparse dictionary,
// then the check that the model is the prior far from the data.
#include "gpmpc/gp/fit.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace gpmpc {
namespace {

std::string number(double x) {
  std::ostringstream s;
  s.precision(6);
  s << x;
  return s.str();
}

}  // namespace

double check_prior_far_from_data(const GpOutput& output, double signal_std_floor) {
  const SeArdHyperparameters& h = output.hyperparameters();
  // exp(log floor) may round one ulp below the floor it came from.
  if (!(h.signal_std >= signal_std_floor * (1 - 1e-12)))
    throw std::invalid_argument("the fitted signal_std " + number(h.signal_std) +
                                " is below its floor " + number(signal_std_floor));
  VectorXd far(output.input_dim());
  for (Index d = 0; d < far.size(); ++d) {
    const double top = output.size() > 0 ? output.inputs().col(d).maxCoeff() : 0.0;
    far[d] = top + 10.0 * h.lengthscales[d];
  }
  if (!far.allFinite())
    throw std::invalid_argument(
        "the fitted model is degenerate: its lengthscales are so long that no double is far "
        "from the data");
  const double mean = output.mean(far);
  const double variance = output.variance(far, Noise::exclude);
  const double prior = h.signal_variance();
  if (!std::isfinite(mean) || !std::isfinite(variance) ||
      !(std::abs(variance - prior) <= 1e-6 * prior))
    throw std::invalid_argument("the fitted model is degenerate: far from the data its mean is " +
                                number(mean) + " and its variance " + number(variance) +
                                ", not the prior variance signal_std² = " + number(prior));
  return variance;
}

GpOutput fit_output(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                    const Eigen::Ref<const VectorXd>& targets, const FitSettings& settings,
                    OutputFitReport* report) {
  const TrainingResult trained = train_hyperparameters(inputs, targets, settings.training);
  const MergedData merged = merge_duplicate_inputs(inputs, targets);
  const std::vector<Index> rows =
      select_dictionary(merged.inputs, trained.hyperparameters, settings.dictionary);
  RowMatrixX<double> dictionary(static_cast<Index>(rows.size()), inputs.cols());
  VectorXd dictionary_targets(dictionary.rows());
  for (Index k = 0; k < dictionary.rows(); ++k) {
    dictionary.row(k) = merged.inputs.row(rows[std::size_t(k)]);
    dictionary_targets[k] = merged.targets[rows[std::size_t(k)]];
  }
  GpOutput output(trained.hyperparameters, std::move(dictionary), std::move(dictionary_targets));
  const double far_variance = check_prior_far_from_data(output, trained.signal_std_floor);
  if (report) {
    report->hyperparameters = trained.hyperparameters;
    report->log_marginal_likelihood = trained.log_marginal_likelihood;
    report->evaluations = trained.evaluations;
    report->points_used = trained.points_used;
    report->duplicates_merged = trained.duplicates_merged;
    report->dictionary_size = output.size();
    report->signal_std_floor = trained.signal_std_floor;
    report->noise_std_floor = trained.noise_std_floor;
    report->far_variance = far_variance;
  }
  return output;
}

GpModel fit_model(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                  const Eigen::Ref<const MatrixXd>& targets, const FitSettings& settings,
                  FitReport* report) {
  if (targets.rows() != inputs.rows())
    throw std::invalid_argument("inputs has " + std::to_string(inputs.rows()) +
                                " rows but targets has " + std::to_string(targets.rows()));
  const std::vector<Index>& sizes = settings.dictionary_sizes;
  if (!sizes.empty() && Index(sizes.size()) != targets.cols())
    throw std::invalid_argument("dictionary_sizes has " + std::to_string(sizes.size()) +
                                " entries but targets has " + std::to_string(targets.cols()) +
                                " outputs");
  for (std::size_t i = 0; i < sizes.size(); ++i)
    if (sizes[i] < 1)
      throw std::invalid_argument("dictionary_sizes[" + std::to_string(i) + "] must be >= 1");
  // Once for all outputs, so that an error about the inputs names no output.
  check_training_inputs(inputs, settings.training);
  if (report) report->outputs.clear();
  std::vector<GpOutput> outputs;
  FitSettings output_settings = settings;
  for (Index i = 0; i < targets.cols(); ++i) {
    if (settings.progress) settings.progress({FitProgress::Stage::started, i, targets.cols()});
    if (!sizes.empty()) output_settings.dictionary.max_size = sizes[std::size_t(i)];
    OutputFitReport output_report;
    try {
      outputs.push_back(fit_output(inputs, targets.col(i), output_settings, &output_report));
    } catch (const TrainingDataError& e) {
      // An input is at fault for every output alike; a target is this output's.
      if (e.role() == TrainingDataError::Role::input) throw;
      throw TrainingDataError(TrainingDataError::Role::target, i, e.cause());
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("output " + std::to_string(i) + ": " + e.what());
    } catch (const std::runtime_error& e) {
      throw std::runtime_error("output " + std::to_string(i) + ": " + e.what());
    }
    if (report) report->outputs.push_back(output_report);
    if (settings.progress)
      settings.progress({FitProgress::Stage::finished, i, targets.cols(), &output_report});
  }
  return GpModel(std::move(outputs));
}

}  // namespace gpmpc

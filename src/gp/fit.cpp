// From data to a GP model: hyperparameters by marginal likelihood, then a sparse dictionary,
// then the check that the model is the prior far from the data.
#include "gpmpc/gp/fit.hpp"

#include <cmath>
#include <iomanip>
#include <sstream>
#include <stdexcept>
#include <string>

namespace gpmpc {
namespace {

std::string number(double x, int digits = 6) {
  std::ostringstream s;
  s.precision(digits);
  s << x;
  return s.str();
}

double rows_rmse(const GpOutput& output, const Eigen::Ref<const RowMatrixX<double>>& inputs,
                 const Eigen::Ref<const VectorXd>& targets) {
  double sum = 0;
  for (Index i = 0; i < inputs.rows(); ++i) {
    const double r = output.mean(inputs.row(i).transpose()) - targets[i];
    sum += r * r;
  }
  return std::sqrt(sum / double(inputs.rows()));
}

std::string remedy(const OutputFitReport& r) {
  switch (r.dictionary_stop) {
    case DictionaryStop::max_size:
      return "it stopped at max_size; raise max_size, or fit a sparse GP on inducing points "
             "(FitSettings::sparse, gpmpc fit --sparse), which conditions on every row";
    case DictionaryStop::time_budget:
      return "it stopped at the time budget; raise time_budget, or fit a sparse GP on inducing "
             "points (FitSettings::sparse, gpmpc fit --sparse), which conditions on every row";
    case DictionaryStop::inducing_points:
      return "it is a sparse GP; raise the number of inducing inputs";
    case DictionaryStop::conditions:
      return "its stop conditions allowed it; lower accuracy_tolerance";
    case DictionaryStop::all_points:
      break;
  }
  return "it holds every point";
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

bool loses_accuracy(const OutputFitReport& report) {
  return report.reference_gap > report.reference_std;
}

// Stopped by the cap or the clock, the dictionary missed its conditions; it is worth a line once
// it also misses the default accuracy, which the user may have traded away knowingly.
bool misses_default_accuracy_at_a_limit(const OutputFitReport& r) {
  const bool at_a_limit = r.dictionary_stop == DictionaryStop::max_size ||
                          r.dictionary_stop == DictionaryStop::time_budget;
  const double tolerance = DictionarySettings{}.accuracy_tolerance;
  return at_a_limit &&
         r.reference_gap * r.reference_gap > tolerance * r.reference_std * r.reference_std;
}

std::string gap_numbers(const OutputFitReport& r) {
  return "on the " + std::to_string(r.held_out) + " points it left out its mean is " +
         number(r.reference_gap, 3) + " (RMS) from the mean of the GP on " +
         std::to_string(r.reference_size) + " points, whose own standard deviation there is " +
         number(r.reference_std, 3);
}

std::string accuracy_warning(const OutputFitReport& r) {
  const std::string dictionary =
      "the dictionary of " + std::to_string(r.dictionary_size) + " points";
  if (loses_accuracy(r))
    return dictionary + " loses more than the noise explains: " + gap_numbers(r) + "; " + remedy(r);
  if (misses_default_accuracy_at_a_limit(r))
    return dictionary + " is less accurate than the default asks (a gap of at most half that " +
           "standard deviation): " + gap_numbers(r) + "; " + remedy(r);
  return {};
}

namespace {

// output.gram_condition(), which must not exceed kMaxGramCondition: beyond it double precision
// does not resolve the variance, and the fit is refused as "<what> = c, above …; <remedy>".
double resolvable_condition(const GpOutput& output, const char* what, const char* remedy) {
  const double condition = output.gram_condition();
  if (!(condition <= kMaxGramCondition)) {
    std::ostringstream message;
    message << std::setprecision(3) << what << " = " << condition << ", above the "
            << kMaxGramCondition << " that double precision resolves; " << remedy;
    throw std::invalid_argument(message.str());
  }
  return condition;
}

// The sparse GP of fit_output(): hyperparameters (and optionally the inducing inputs) by the
// VFE bound or the FITC likelihood on every row, then the checks of a dictionary's output.
GpOutput fit_sparse_output(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                           const Eigen::Ref<const VectorXd>& targets, const FitSettings& settings,
                           OutputFitReport* report) {
  SparseTrainingSettings sparse;
  sparse.training = settings.training;
  sparse.inducing = settings.sparse->inducing;
  sparse.approximation = settings.sparse->approximation;
  sparse.optimize_inducing = settings.sparse->optimize_inducing;
  const SparseTrainingResult trained = train_sparse_hyperparameters(inputs, targets, sparse);
  GpOutput output = to_gp_output(trained.posterior);
  const double far_variance = check_prior_far_from_data(output, trained.signal_std_floor);
  const double condition = resolvable_condition(output, "the inducing inputs' Kuu has cond(Kuu)",
                                                "use fewer inducing inputs");
  if (report) {
    *report = OutputFitReport{};
    report->hyperparameters = trained.hyperparameters;
    report->log_marginal_likelihood = trained.log_likelihood;
    report->evaluations = trained.evaluations;
    report->points_used = inputs.rows();
    report->dictionary_size = output.size();
    report->dictionary_stop = DictionaryStop::inducing_points;
    report->rows_rmse = rows_rmse(output, inputs, targets);
    report->signal_std_floor = trained.signal_std_floor;
    report->noise_std_floor = trained.noise_std_floor;
    report->far_variance = far_variance;
    report->gram_condition = condition;
  }
  return output;
}

}  // namespace

GpOutput fit_output(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                    const Eigen::Ref<const VectorXd>& targets, const FitSettings& settings,
                    OutputFitReport* report) {
  if (settings.sparse) return fit_sparse_output(inputs, targets, settings, report);
  const TrainingResult trained = train_hyperparameters(inputs, targets, settings.training);
  const MergedData merged = merge_duplicate_inputs(inputs, targets);
  const DictionarySelection selection = select_dictionary(
      merged.inputs, merged.targets, trained.hyperparameters, settings.dictionary);
  const std::vector<Index>& rows = selection.points;
  RowMatrixX<double> dictionary(static_cast<Index>(rows.size()), inputs.cols());
  VectorXd dictionary_targets(dictionary.rows());
  for (Index k = 0; k < dictionary.rows(); ++k) {
    dictionary.row(k) = merged.inputs.row(rows[std::size_t(k)]);
    dictionary_targets[k] = merged.targets[rows[std::size_t(k)]];
  }
  GpOutput output(trained.hyperparameters, std::move(dictionary), std::move(dictionary_targets));
  const double far_variance = check_prior_far_from_data(output, trained.signal_std_floor);
  const double condition = resolvable_condition(output, "the dictionary's Gram matrix has cond(K)",
                                                "raise min_noise_ratio or keep fewer points");
  if (report) {
    report->hyperparameters = trained.hyperparameters;
    report->log_marginal_likelihood = trained.log_marginal_likelihood;
    report->evaluations = trained.evaluations;
    report->points_used = trained.points_used;
    report->duplicates_merged = trained.duplicates_merged;
    report->dictionary_size = output.size();
    report->dictionary_stop = selection.stop;
    report->rows_rmse = rows_rmse(output, inputs, targets);
    report->held_out = selection.left_out;
    report->reference_size = selection.reference_size;
    report->reference_gap = selection.gap_rms;
    report->reference_std = selection.reference_std;
    report->signal_std_floor = trained.signal_std_floor;
    report->noise_std_floor = trained.noise_std_floor;
    report->far_variance = far_variance;
    report->gram_condition = condition;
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
    if (!sizes.empty()) {
      output_settings.dictionary.max_size = sizes[std::size_t(i)];
      if (settings.sparse) output_settings.sparse->inducing = sizes[std::size_t(i)];
    }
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

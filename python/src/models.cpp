// GpModel: load, save, JSON text, predict, fit.
#include <pybind11/stl.h>

#include "common.hpp"
#include "gpmpc/gp/fit.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "settings.hpp"

namespace gpmpc::python {
namespace {

// Posterior means and variances (N × nz each) at the N points of `points` (N × D): one
// output at a time, so that its dictionary stays in cache over the points.
py::tuple predict(const GpModel& model, const Array& points, bool noise) {
  const Index nz = model.output_dim();
  MatrixXd buffer;
  const MatrixView x = matrix_view(points, "X", -1, model.input_dim(), buffer);
  if (!x.allFinite()) throw py::value_error("X contains NaN or Inf");
  py::array_t<double> mean({x.rows(), nz}), variance({x.rows(), nz});
  auto m = mean.mutable_unchecked<2>();
  auto v = variance.mutable_unchecked<2>();
  VectorXd work(model.max_dictionary_size()), w(model.input_dim());
  const Noise n = noise ? Noise::include : Noise::exclude;
  for (Index i = 0; i < nz; ++i) {
    const GpOutput& output = model.output(i);
    auto scratch = work.head(output.size());
    for (Index p = 0; p < x.rows(); ++p) {
      w = x.row(p).transpose();
      m(p, i) = output.mean(w);
      v(p, i) = output.variance(w, n, scratch);
    }
  }
  return py::make_tuple(mean, variance);
}

// fit_model's keyword options: the fields of TrainingSettings and DictionarySettings.
FitSettings fit_settings(const py::kwargs& options) {
  FitSettings s;
  const SettingsFields<TrainingSettings> training = training_fields();
  const SettingsFields<DictionarySettings> dictionary = dictionary_fields();
  SparseFitSettings sparse;
  bool sparse_options = false;  // inducing or optimize_inducing given
  for (const auto& [key, value] : options) {
    const std::string name = py::str(key);
    if (name == "dictionary_sizes") {  // FitSettings' own field: one size per output
      s.dictionary_sizes = from_python<std::vector<Index>>(value);
    } else if (name == "sparse") {  // None: a dictionary; "vfe" or "fitc": a sparse GP
      if (!value.is_none()) {
        try {
          sparse.approximation = parse_sparse_approximation(from_python<std::string>(value));
        } catch (const std::invalid_argument& e) {
          throw py::value_error(std::string("sparse: ") + e.what());
        }
        s.sparse = sparse;
      }
    } else if (name == "inducing") {
      sparse.inducing = from_python<Index>(value);
      if (sparse.inducing < 1) throw py::value_error("inducing must be >= 1");
      sparse_options = true;
    } else if (name == "optimize_inducing") {
      sparse.optimize_inducing = from_python<bool>(value);
      sparse_options = true;
    } else if (!training.set(s.training, name, value) &&
               !dictionary.set(s.dictionary, name, value)) {
      throw py::type_error("fit_model() got an unexpected keyword argument '" + name +
                           "' (options: " + training.names() + ", " + dictionary.names() +
                           ", dictionary_sizes, sparse, inducing, optimize_inducing)");
    }
  }
  if (s.sparse) {
    sparse.approximation = s.sparse->approximation;
    s.sparse = sparse;
  } else if (sparse_options) {
    throw py::value_error("inducing and optimize_inducing need sparse='vfe' or 'fitc'");
  }
  return s;
}

// A file that cannot be read or written: OSError, with the C++ message.
[[noreturn]] void raise_os_error(const std::runtime_error& e) {
  PyErr_SetString(PyExc_OSError, e.what());
  throw py::error_already_set();
}

py::dict output_dict(const GpOutput& o) {
  py::dict d;
  d["signal_std"] = o.hyperparameters().signal_std;
  d["lengthscales"] = VectorXd(o.hyperparameters().lengthscales);
  d["noise_std"] = o.hyperparameters().noise_std;
  d["prior_mean"] = o.prior_mean();
  d["output_scale"] = o.output_scale();
  d["dictionary_size"] = o.size();
  d["sparse"] = o.sparse();
  d["gram_condition"] = o.gram_condition();
  return d;
}

// What fit_model() did for one output, as `gpmpc fit --json` prints it (docs/fitting.md).
py::dict report_dict(const OutputFitReport& r) {
  py::dict d;
  d["signal_std"] = r.hyperparameters.signal_std;
  d["lengthscales"] = VectorXd(r.hyperparameters.lengthscales);
  d["noise_std"] = r.hyperparameters.noise_std;
  d["log_marginal_likelihood"] = r.log_marginal_likelihood;
  d["points_used"] = r.points_used;
  d["duplicates_merged"] = r.duplicates_merged;
  d["dictionary_size"] = r.dictionary_size;
  d["dictionary_stop"] = to_string(r.dictionary_stop);
  d["rows_rmse"] = r.rows_rmse;
  d["held_out"] = r.held_out;
  d["reference_size"] = r.reference_size;
  d["reference_gap"] = r.reference_gap;
  d["reference_std"] = r.reference_std;
  d["gram_condition"] = r.gram_condition;
  const std::string warning = accuracy_warning(r);
  d["warning"] = warning.empty() ? py::object(py::none()) : py::object(py::str(warning));
  d["signal_std_floor"] = r.signal_std_floor;
  d["noise_std_floor"] = r.noise_std_floor;
  return d;
}

std::pair<RowMatrixX<double>, MatrixXd> fit_data(const Array& inputs, const Array& targets) {
  RowMatrixX<double> w = to_matrix(inputs, "W");
  MatrixXd z;
  if (targets.ndim() == 1)
    z = to_vector(targets, "Z", w.rows());
  else
    z = to_matrix(targets, "Z", w.rows(), -1);
  return {std::move(w), std::move(z)};
}

}  // namespace

SettingsFields<TrainingSettings> training_fields() {
  SettingsFields<TrainingSettings> f;
  f.add("max_iterations", &TrainingSettings::max_iterations)
      .add("restarts", &TrainingSettings::restarts)
      .add("seed", &TrainingSettings::seed)
      .add("max_points", &TrainingSettings::max_points)
      .add("min_noise_ratio", &TrainingSettings::min_noise_ratio)
      .add("gradient_tolerance", &TrainingSettings::gradient_tolerance)
      .add("min_points", &TrainingSettings::min_points)
      .add("min_signal_ratio", &TrainingSettings::min_signal_ratio)
      .add("min_signal_std", &TrainingSettings::min_signal_std)
      .add("min_lengthscale_ratio", &TrainingSettings::min_lengthscale_ratio)
      .add("max_lengthscale_ratio", &TrainingSettings::max_lengthscale_ratio);
  return f;
}

SettingsFields<DictionarySettings> dictionary_fields() {
  SettingsFields<DictionarySettings> f;
  f.add("accuracy_tolerance", &DictionarySettings::accuracy_tolerance)
      .add("variance_threshold", &DictionarySettings::variance_threshold)
      .add("max_dictionary_size", &DictionarySettings::max_size)
      .add("dictionary_time_budget", &DictionarySettings::time_budget)
      .add("reference_size", &DictionarySettings::reference_size);
  return f;
}

void bind_models(py::module_& m) {
  py::class_<GpModel, std::shared_ptr<GpModel>>(m, "GpModel", R"doc(
nz independent scalar Gaussian processes (SE-ARD kernel) on a common input w in R^D.

Load one with load_model(), fit one with fit_model(), convert scikit-learn's with
from_sklearn(), or parse gpmpc.gp/1 text with GpModel.from_json(). A model is immutable from
Python; evaluators, systems and controllers built on it keep it alive.)doc")
      .def_static(
          "from_json",
          [](const std::string& text) { return std::make_shared<GpModel>(from_json(text)); },
          py::arg("text"),
          "Parses gpmpc.gp/1 JSON text (docs/model-format.md). Raises ValueError naming the "
          "first problem.")
      .def(
          "to_json", [](const GpModel& model) { return to_json(model); },
          "The model as gpmpc.gp/1 JSON text (round-trip precision).")
      .def(
          "save",
          [](const GpModel& model, const std::string& path) {
            try {
              save_model(model, path);
            } catch (const std::runtime_error& e) {
              raise_os_error(e);
            }
          },
          py::arg("path"), "Writes the model file (gpmpc.gp/1). Raises OSError if it cannot.")
      .def_property_readonly("input_dim", &GpModel::input_dim, "D, the input dimension.")
      .def_property_readonly("output_dim", &GpModel::output_dim, "nz, the number of outputs.")
      .def(
          "output",
          [](const GpModel& model, Index i) {
            if (i < 0 || i >= model.output_dim())
              throw py::index_error("output " + std::to_string(i) + " of a model with " +
                                    std::to_string(model.output_dim()) + " outputs");
            return output_dict(model.output(i));
          },
          py::arg("i"),
          "Output i's hyperparameters, prior mean, output scale, dictionary size, sparse "
          "(inducing inputs in place of a dictionary) and "
          "gram_condition, cond(K) of its Gram matrix (a dict).")
      .def("predict", &predict, py::arg("X"), py::arg("noise") = false, R"doc(
Posterior mean and variance of every output at the N rows of X (N x D).

Returns (mean, variance), two N x nz arrays. noise=True adds each output's noise variance
(the variance of a new measurement); the default is the latent function's variance.)doc")
      .def("__repr__", [](const GpModel& model) {
        std::string sizes;
        for (Index i = 0; i < model.output_dim(); ++i)
          sizes += (i ? ", " : "") + std::to_string(model.output(i).size());
        return "<gpmpc.GpModel: " + std::to_string(model.output_dim()) + " outputs on " +
               std::to_string(model.input_dim()) + " inputs, dictionaries [" + sizes + "]>";
      });

  m.def(
      "load_model",
      [](const std::string& path) {
        try {
          return std::make_shared<GpModel>(load_model(path));
        } catch (const std::runtime_error& e) {  // the file could not be read (malformed:
          raise_os_error(e);                     // std::invalid_argument, a ValueError)
        }
      },
      py::arg("path"),
      "Reads a gpmpc.gp/1 model file. Raises OSError if it cannot be read, ValueError (the "
      "path and the first problem) if it is malformed.");

  m.def(
      "fit_model",
      [](const Array& inputs, const Array& targets, const py::kwargs& options) {
        const FitSettings settings = fit_settings(options);
        const auto [w, z] = fit_data(inputs, targets);
        return std::make_shared<GpModel>(fit_model(w, z, settings));
      },
      py::arg("W"), py::arg("Z"), R"doc(
Fits one GP per column of Z (N x nz, or a vector for one output) on the inputs W (N x D):
hyperparameters by marginal likelihood, then a dictionary by maximum posterior variance
(docs/fitting.md).

Options (keywords, defaults of TrainingSettings and DictionarySettings): max_iterations,
restarts, seed, max_points, min_noise_ratio, gradient_tolerance, min_points,
min_signal_ratio, min_signal_std, min_lengthscale_ratio, max_lengthscale_ratio,
accuracy_tolerance, variance_threshold, max_dictionary_size, dictionary_time_budget,
reference_size; and dictionary_sizes, a list of one dictionary size per output (exact with
variance_threshold=0). sparse='vfe' or 'fitc' fits a sparse GP on inducing inputs, trained on
every row, instead of a dictionary: inducing (M per output, default 100; dictionary_sizes
sets one per output) and optimize_inducing (also train the inducing inputs). Data no GP can be fitted to raise ValueError naming the cause and the
column. fit_model_with_report() also returns what the fit kept.)doc");

  m.def(
      "fit_model_with_report",
      [](const Array& inputs, const Array& targets, const py::kwargs& options) {
        const FitSettings settings = fit_settings(options);
        const auto [w, z] = fit_data(inputs, targets);
        FitReport report;
        auto model = std::make_shared<GpModel>(fit_model(w, z, settings, &report));
        py::list outputs;
        for (const OutputFitReport& r : report.outputs) outputs.append(report_dict(r));
        return py::make_tuple(model, outputs);
      },
      py::arg("W"), py::arg("Z"), R"doc(
fit_model() with its report: returns (model, reports), one dict per output with the
hyperparameters, the log marginal likelihood, the dictionary size and why it stopped
(dictionary_stop), the dictionary's RMSE on the rows (rows_rmse), its RMS gap to the mean of
the GP on every point over the held-out points (reference_gap, held_out, reference_size), that
GP's standard deviation there (reference_std), and warning: a line when the dictionary loses
more than the noise explains, else None (docs/fitting.md).)doc");
}

}  // namespace gpmpc::python

// `gpmpc`: fit a GP model from a CSV file, predict with it, and evaluate the moments of its
// output at an uncertain input. Usage and exit statuses: docs/cli.md.
//
// Every error is one line on stderr ("gpmpc: <problem>") so that scripts can show or grep it;
// status 2 means the input was at fault (arguments, files, data), 1 that the tool failed.

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <charconv>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "csv.hpp"
#include "gpmpc/gp/fit.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "gpmpc/moments/evaluator.hpp"
#include "gpmpc/version.hpp"
#include "qp_solve.hpp"

namespace {

// What a rejected moment input means, for the one-line error (the status names are terse).
const char* describe(gpmpc::MomentStatus status) {
  switch (status) {
    case gpmpc::MomentStatus::success:
      return "success";
    case gpmpc::MomentStatus::input_not_finite:
      return "input mean or covariance is not finite";
    case gpmpc::MomentStatus::covariance_not_symmetric:
      return "input covariance is not symmetric";
    case gpmpc::MomentStatus::covariance_not_psd:
      return "input covariance is not positive semi-definite";
    case gpmpc::MomentStatus::numerical_failure:
      return "moments overflowed (input far outside the model's scale)";
    case gpmpc::MomentStatus::inaccurate:
      return "moments not resolved in double precision (ill-conditioned model)";
  }
  return "unknown status";
}

using gpmpc::GpModel;
using gpmpc::Index;
using gpmpc::MatrixXd;
using gpmpc::VectorXd;
using gpmpc::cli::InputError;
// Keys in the documented order ("mean", "cov", "cross_cov"), not alphabetical.
using ordered_json = nlohmann::ordered_json;

constexpr int kExitInput = 2;
constexpr int kExitFailure = 1;

// ---------------------------------------------------------------------------------------------
// Arguments of each subcommand, filled by CLI11.

struct FitArgs {
  std::string data, inputs, outputs, model_out;
  gpmpc::FitSettings options;  // its defaults are the library's, and the help shows them
  bool json = false;           // the report as JSON on stdout instead of the summary
  bool progress = false;       // progress lines on stderr even when it is not a terminal
};

struct PredictArgs {
  std::string model, at, points;
  bool noise = false;
};

struct MomentsArgs {
  std::string model, mean, cov, method = "exact";
  bool noise = false;
};

// ---------------------------------------------------------------------------------------------
// Helpers.

GpModel load(const std::string& path) {
  if (path == gpmpc::cli::kStdinPath) {
    const std::string text = gpmpc::cli::read_text(path, "model file");
    try {
      return gpmpc::from_json(text);
    } catch (const std::invalid_argument& e) {
      throw InputError(gpmpc::cli::display_name(path) + ": " + e.what());
    }
  }
  try {
    return gpmpc::load_model(path);
  } catch (const std::exception& e) {  // unreadable (runtime_error) or malformed (invalid_argument)
    throw InputError(e.what());
  }
}

VectorXd to_vector(const std::vector<double>& v) {
  return Eigen::Map<const VectorXd>(v.data(), static_cast<Index>(v.size()));
}

// A model's input as given on the command line: exactly D finite values.
VectorXd input_vector(const std::string& text, const std::string& option, Index dim) {
  const std::vector<double> values = gpmpc::cli::parse_number_list(text, option);
  if (static_cast<Index>(values.size()) != dim)
    throw InputError(option + ": expected " + std::to_string(dim) +
                     (dim == 1 ? " value" : " values") + " (model input_dim), got " +
                     std::to_string(values.size()));
  return to_vector(values);
}

template <typename Derived>
ordered_json vector_json(const Eigen::MatrixBase<Derived>& v) {
  ordered_json out = ordered_json::array();
  for (Index i = 0; i < v.size(); ++i) out.push_back(double(v[i]));
  return out;
}

template <typename Derived>
ordered_json matrix_json(const Eigen::MatrixBase<Derived>& m) {
  ordered_json out = ordered_json::array();
  for (Index r = 0; r < m.rows(); ++r) out.push_back(vector_json(m.row(r)));
  return out;
}

gpmpc::MomentMethod parse_method(const std::string& name) {
  if (name == "exact") return gpmpc::MomentMethod::exact;
  if (name == "taylor") return gpmpc::MomentMethod::taylor;
  if (name == "mean") return gpmpc::MomentMethod::mean_equivalent;
  throw InputError("--method: unknown method '" + name + "' (expected exact, taylor or mean)");
}

// CLI11's own range checks print their bounds as 300-digit numbers; these say what is wanted.
CLI::Validator integer_at_least(unsigned long long min) {
  return CLI::Validator(
      [min](std::string& text) -> std::string {
        unsigned long long v = 0;
        const char* end = text.data() + text.size();
        const auto [ptr, ec] = std::from_chars(text.data(), end, v);
        if (ec != std::errc() || ptr != end || v < min)
          return "expected an integer >= " + std::to_string(min) + ", got '" + text + "'";
        return {};
      },
      "");
}

CLI::Validator fraction() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!gpmpc::cli::parse_number(text, v) || v < 0 || v > 1)
          return "expected a number in [0, 1], got '" + text + "'";
        return {};
      },
      "");
}

CLI::Validator non_negative() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!gpmpc::cli::parse_number(text, v) || v < 0)
          return "expected a number >= 0, got '" + text + "'";
        return {};
      },
      "");
}

CLI::Validator positive() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        double v = 0;
        if (!gpmpc::cli::parse_number(text, v) || !(v > 0))
          return "expected a number > 0, got '" + text + "'";
        return {};
      },
      "");
}

// ---------------------------------------------------------------------------------------------
// Subcommands.

// The fit's report as one JSON object: per output its column, hyperparameters, dictionary
// size and what it kept, duplicates merged, floors and log likelihood.
ordered_json fit_report_json(const gpmpc::FitReport& report,
                             const std::vector<std::string>& output_names,
                             const std::vector<std::string>& input_names, Index rows,
                             const std::string& model_path) {
  ordered_json result;
  result["rows"] = rows;
  result["inputs"] = input_names;
  result["outputs"] = ordered_json::array();
  for (std::size_t k = 0; k < report.outputs.size(); ++k) {
    const gpmpc::OutputFitReport& o = report.outputs[k];
    ordered_json j;
    j["name"] = output_names[k];
    j["signal_std"] = o.hyperparameters.signal_std;
    j["lengthscales"] = vector_json(o.hyperparameters.lengthscales);
    j["noise_std"] = o.hyperparameters.noise_std;
    j["log_marginal_likelihood"] = o.log_marginal_likelihood;
    j["points_used"] = o.points_used;
    j["duplicates_merged"] = o.duplicates_merged;
    j["dictionary_size"] = o.dictionary_size;
    j["dictionary_stop"] = gpmpc::to_string(o.dictionary_stop);
    j["rows_rmse"] = o.rows_rmse;
    j["held_out"] = o.held_out;
    j["reference_size"] = o.reference_size;
    j["reference_gap"] = o.reference_gap;
    j["reference_std"] = o.reference_std;
    j["gram_condition"] = o.gram_condition;
    const std::string warning = gpmpc::accuracy_warning(o);
    j["warning"] = warning.empty() ? ordered_json() : ordered_json(warning);
    j["signal_std_floor"] = o.signal_std_floor;
    j["noise_std_floor"] = o.noise_std_floor;
    result["outputs"].push_back(j);
  }
  result["model"] = model_path;
  return result;
}

int run_fit(const FitArgs& args) {
  const gpmpc::cli::CsvTable table = gpmpc::cli::read_csv(args.data);
  const std::vector<Index> in = gpmpc::cli::resolve_columns(table, args.inputs, "--inputs");
  const std::vector<Index> out = gpmpc::cli::resolve_columns(table, args.outputs, "--outputs");
  for (const Index i : in)
    for (const Index o : out)
      if (i == o)
        throw InputError("column '" + table.columns[std::size_t(i)] +
                         "' is in both --inputs and --outputs");
  // Fail before a long fit, not after it, if the model cannot be written where asked.
  const auto parent = std::filesystem::path(args.model_out).parent_path();
  std::error_code ec;
  if (!parent.empty() && !std::filesystem::is_directory(parent, ec))
    throw InputError("-o: directory '" + parent.string() + "' does not exist");

  const Index n = table.values.rows();
  gpmpc::RowMatrixX<double> x(n, static_cast<Index>(in.size()));
  MatrixXd y(n, static_cast<Index>(out.size()));
  for (std::size_t k = 0; k < in.size(); ++k) x.col(Index(k)) = table.values.col(in[k]);
  for (std::size_t k = 0; k < out.size(); ++k) y.col(Index(k)) = table.values.col(out[k]);
  auto column_names = [&](const std::vector<Index>& columns) {
    std::vector<std::string> names;
    for (const Index c : columns) names.push_back(table.columns[std::size_t(c)]);
    return names;
  };
  const std::vector<std::string> input_names = column_names(in);
  const std::vector<std::string> output_names = column_names(out);

  gpmpc::FitSettings options = args.options;
  // Scripts capture stderr and expect one error line there: progress only for a person at a
  // terminal, or when asked for.
  if (args.progress || ::isatty(::fileno(stderr)))
    options.progress = [&](const gpmpc::FitProgress& p) {
      if (p.stage == gpmpc::FitProgress::Stage::started)
        std::cerr << "fitting output " << p.output + 1 << "/" << p.outputs << " ("
                  << output_names[std::size_t(p.output)] << ") ..." << std::endl;
    };
  GpModel model;
  gpmpc::FitReport report;
  try {
    model = gpmpc::fit_model(x, y, options, &report);
  } catch (const gpmpc::TrainingDataError& e) {  // one column cannot be fitted: name it
    const bool input = e.role() == gpmpc::TrainingDataError::Role::input;
    const std::string& name =
        input ? input_names[std::size_t(e.column())] : output_names[std::size_t(e.column())];
    throw InputError("fit: " + std::string(input ? "input" : "output") + " column '" + name + "' " +
                     e.cause());
  } catch (const std::invalid_argument& e) {  // the data or options are unusable
    throw InputError(std::string("fit: ") + e.what());
  }

  auto joined = [](const std::vector<std::string>& names) {
    std::string s;
    for (const std::string& name : names) s += (s.empty() ? "" : ", ") + name;
    return s;
  };
  std::ostringstream summary;
  summary << std::setprecision(4);
  summary << "fitted " << out.size() << (out.size() == 1 ? " output" : " outputs") << " on " << n
          << " points of " << args.data << "; inputs: " << joined(input_names) << "\n";
  for (std::size_t k = 0; k < out.size(); ++k) {
    const gpmpc::OutputFitReport& o = report.outputs[k];
    const auto& h = o.hyperparameters;
    summary << "  " << output_names[k] << ": signal_std " << h.signal_std << ", noise_std "
            << h.noise_std << ", lengthscales [";
    for (Index d = 0; d < h.lengthscales.size(); ++d)
      summary << (d ? ", " : "") << h.lengthscales[d];
    summary << "], dictionary " << o.dictionary_size << " of " << n << " points";
    if (o.duplicates_merged > 0) summary << " (" << o.duplicates_merged << " repeated rows merged)";
    summary << "\n    RMSE on the rows " << o.rows_rmse;
    if (o.held_out > 0)
      summary << "; on " << o.held_out << " held-out points " << o.reference_gap
              << " (RMS) from the mean of the GP on " << o.reference_size
              << " points, whose std there is " << o.reference_std;
    summary << "; cond(K) " << o.gram_condition << "\n";
    // One line per output on stderr, in both modes: a script reading --json sees it too.
    const std::string warning = gpmpc::accuracy_warning(o);
    if (!warning.empty())
      std::cerr << "gpmpc fit: warning: output '" << output_names[k] << "': " << warning << "\n";
  }

  try {
    gpmpc::save_model(model, args.model_out);
  } catch (const std::runtime_error& e) {
    throw InputError(e.what());
  }
  summary << "model written to " << args.model_out << "\n";
  if (args.json)
    std::cout << fit_report_json(report, output_names, input_names, n, args.model_out).dump()
              << "\n";
  else
    std::cout << summary.str();
  return 0;
}

// `--at`: one point; every output's mean and its variance without and with noise.
int predict_at(const GpModel& model, const std::string& at) {
  const VectorXd w = input_vector(at, "--at", model.input_dim());
  VectorXd mean(model.output_dim()), var(model.output_dim()), var_noise(model.output_dim());
  for (Index i = 0; i < model.output_dim(); ++i) {
    const gpmpc::GpOutput& o = model.output(i);
    mean[i] = o.mean(w);
    var[i] = o.variance(w, gpmpc::Noise::exclude);
    var_noise[i] = o.variance(w, gpmpc::Noise::include);
  }
  ordered_json result;
  result["mean"] = vector_json(mean);
  result["variance"] = vector_json(var);
  result["variance_with_noise"] = vector_json(var_noise);
  std::cout << result.dump() << "\n";
  return 0;
}

// `--points`: one row of means and one of variances per point (a row of the file).
int predict_points(const GpModel& model, const std::string& path, gpmpc::Noise noise) {
  const gpmpc::RowMatrixX<double> points = gpmpc::cli::read_points(path, model.input_dim());
  MatrixXd mean(points.rows(), model.output_dim()), var(points.rows(), model.output_dim());
  VectorXd work(model.max_dictionary_size());
  for (Index i = 0; i < model.output_dim(); ++i) {
    const gpmpc::GpOutput& o = model.output(i);
    auto scratch = work.head(o.size());
    for (Index p = 0; p < points.rows(); ++p) {
      mean(p, i) = o.mean(points.row(p).transpose());
      var(p, i) = o.variance(points.row(p).transpose(), noise, scratch);
    }
  }
  ordered_json result;
  result["mean"] = matrix_json(mean);
  result["variance"] = matrix_json(var);
  std::cout << result.dump() << "\n";
  return 0;
}

int run_predict(const PredictArgs& args) {
  if (args.at.empty() && args.points.empty())
    throw InputError("--at or --points is required (see 'gpmpc predict --help')");
  if (args.model == gpmpc::cli::kStdinPath && args.points == gpmpc::cli::kStdinPath)
    throw InputError("--model and --points cannot both read standard input ('-')");
  const GpModel model = load(args.model);
  if (!args.points.empty())
    return predict_points(model, args.points,
                          args.noise ? gpmpc::Noise::include : gpmpc::Noise::exclude);
  return predict_at(model, args.at);
}

int run_moments(const MomentsArgs& args) {
  const gpmpc::MomentMethod method = parse_method(args.method);
  const GpModel model = load(args.model);
  const Index dim = model.input_dim();
  const VectorXd mean = input_vector(args.mean, "--mean", dim);
  const std::vector<double> cov_values = gpmpc::cli::parse_number_list(args.cov, "--cov");
  if (static_cast<Index>(cov_values.size()) != dim * dim)
    throw InputError("--cov: expected " + std::to_string(dim * dim) +
                     " values (input_dim² = " + std::to_string(dim) + "×" + std::to_string(dim) +
                     ", row-major), got " + std::to_string(cov_values.size()));
  const MatrixXd cov = Eigen::Map<const gpmpc::RowMatrixX<double>>(cov_values.data(), dim, dim);

  gpmpc::MomentEvaluator evaluator(model,
                                   args.noise ? gpmpc::Noise::include : gpmpc::Noise::exclude);
  gpmpc::Moments moments = evaluator.make_result();
  const gpmpc::MomentStatus status = evaluator.evaluate(method, mean, cov, moments);
  if (!gpmpc::holds_moments(status)) throw InputError(std::string("moments: ") + describe(status));

  ordered_json result;
  result["mean"] = vector_json(moments.mean);
  result["cov"] = matrix_json(moments.cov);
  result["cross_cov"] = matrix_json(moments.cross_cov);
  result["accurate"] = status == gpmpc::MomentStatus::success;
  std::cout << result.dump() << "\n";
  return 0;
}

// The single line we print for an error: CLI11's messages may span lines.
void report(const std::string& message) {
  std::string line = message;
  for (char& c : line)
    if (c == '\n' || c == '\r') c = ' ';
  while (!line.empty() && line.back() == ' ') line.pop_back();
  std::cerr << "gpmpc: " << line << std::endl;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"gpmpc " + std::string(gpmpc::version) +
                   ": Gaussian-process models for model predictive control.\n"
                   "Fit a model to CSV data, predict with it, and propagate an uncertain input "
                   "through it.",
               "gpmpc"};
  app.set_version_flag("--version", std::string("gpmpc ") + gpmpc::version);
  app.require_subcommand(1);
  app.footer(
      "Exit status: 0 success, 2 bad arguments or input files, 1 internal failure.\n"
      "See docs/cli.md.");

  FitArgs fit;
  CLI::App* fit_cmd = app.add_subcommand(
      "fit", "Train one GP per output column on CSV data and write a gpmpc.gp/1 model file.");
  fit_cmd->add_option("--data", fit.data, "CSV file with a header row of column names")
      ->type_name("FILE")
      ->required();
  fit_cmd
      ->add_option("--inputs", fit.inputs,
                   "Input columns, comma-separated names (or 0-based indices)")
      ->type_name("COLS")
      ->required();
  fit_cmd
      ->add_option("--outputs", fit.outputs,
                   "Output columns, comma-separated names (or 0-based indices)")
      ->type_name("COLS")
      ->required();
  fit_cmd->add_option("-o,--out", fit.model_out, "Model file to write (gpmpc.gp/1 JSON)")
      ->type_name("FILE")
      ->required();
  fit_cmd
      ->add_option("--max-dictionary", fit.options.dictionary.max_size,
                   "Most dictionary points per output")
      ->type_name("N>=1")
      ->check(integer_at_least(1))
      ->capture_default_str();
  fit_cmd
      ->add_option("--tolerance", fit.options.dictionary.accuracy_tolerance,
                   "Stop adding dictionary points once, over the points left out, the mean "
                   "squared gap between the dictionary GP's mean and the all-points GP's is at "
                   "most this multiple of the all-points GP's variance (0: every point up to "
                   "--max-dictionary)")
      ->type_name("TOL>=0")
      ->check(non_negative())
      ->capture_default_str();
  fit_cmd
      ->add_option("--threshold", fit.options.dictionary.variance_threshold,
                   "And not before the largest posterior variance is below this fraction of the "
                   "prior variance (1: no such condition; 0: every point up to --max-dictionary)")
      ->type_name("T in [0,1]")
      ->check(fraction())
      ->capture_default_str();
  fit_cmd
      ->add_option("--time-budget", fit.options.dictionary.time_budget,
                   "Stop adding dictionary points after this many seconds")
      ->type_name("SECONDS>0")
      ->check(positive())
      ->capture_default_str();
  fit_cmd
      ->add_option("--restarts", fit.options.training.restarts,
                   "Extra random starts of the hyperparameter optimisation")
      ->type_name("R>=0")
      ->check(integer_at_least(0))
      ->capture_default_str();
  fit_cmd->add_option("--seed", fit.options.training.seed, "Seed of the restarts and subset")
      ->type_name("S>=0")
      ->check(integer_at_least(0))
      ->capture_default_str();
  fit_cmd
      ->add_option("--max-points", fit.options.training.max_points,
                   "Train the hyperparameters on a random subset of at most this many points")
      ->type_name("M>=1")
      ->check(integer_at_least(1))
      ->capture_default_str();
  fit_cmd
      ->add_option("--min-signal-std", fit.options.training.min_signal_std,
                   "Floor of every output's signal_std (0: none; needed to fit a target that is "
                   "zero in every row)")
      ->type_name("S>=0")
      ->check(non_negative())
      ->capture_default_str();
  fit_cmd->add_flag(
      "--json", fit.json,
      "Print the fit's report (hyperparameters, dictionary sizes and what they kept, "
      "repeated rows merged, log likelihood per output) as one JSON object instead of the summary");
  fit_cmd->add_flag("--progress", fit.progress,
                    "Show a progress line per output on stderr even when it is not a terminal");

  PredictArgs predict;
  CLI::App* predict_cmd = app.add_subcommand(
      "predict",
      "Posterior mean and variance of every output at one input (--at) or at every point of a "
      "CSV file (--points); prints JSON.");
  predict_cmd->add_option("--model", predict.model, "Model file (gpmpc.gp/1; - for stdin)")
      ->type_name("FILE")
      ->required();
  CLI::Option* at_opt =
      predict_cmd->add_option("--at", predict.at, "Input x1,...,xD")->type_name("X");
  CLI::Option* points_opt =
      predict_cmd
          ->add_option("--points", predict.points,
                       "CSV file of inputs, one point of D values per line, optional header "
                       "(- for stdin)")
          ->type_name("FILE")
          ->excludes(at_opt);
  predict_cmd
      ->add_flag("--noise", predict.noise,
                 "With --points: add each output's noise variance to its variance")
      ->needs(points_opt);

  MomentsArgs moments;
  CLI::App* moments_cmd =
      app.add_subcommand("moments",
                         "Mean, covariance and input-output covariance of g(w), w ~ N(mean, cov); "
                         "prints JSON.");
  moments_cmd->add_option("--model", moments.model, "Model file (gpmpc.gp/1; - for stdin)")
      ->type_name("FILE")
      ->required();
  moments_cmd->add_option("--mean", moments.mean, "Input mean m1,...,mD")
      ->type_name("M")
      ->required();
  moments_cmd
      ->add_option("--cov", moments.cov, "Input covariance c11,c12,...,cDD (D² values, row-major)")
      ->type_name("C")
      ->required();
  moments_cmd
      ->add_option("--method", moments.method,
                   "exact (moment matching, eq. 10), taylor (first order, eq. 9) or mean "
                   "(mean equivalence)")
      ->type_name("NAME")
      ->capture_default_str();
  moments_cmd->add_flag("--noise", moments.noise,
                        "Add each output's noise variance to the diagonal of cov");

  gpmpc::cli::QpSolveArgs qp_solve;
  CLI::App* qp_cmd = app.add_subcommand("qp", "Quadratic programs in gpmpc.qp/1 files.");
  qp_cmd->require_subcommand(1);
  CLI::App* qp_solve_cmd = qp_cmd->add_subcommand(
      "solve",
      "Solve a gpmpc.qp/1 file (dense or stage form); prints status, iterations, objective, x "
      "(for a stage file the inputs u0..u(Np-1)), time_s and the active set as JSON.");
  qp_solve_cmd->add_option("file", qp_solve.file, "QP file (gpmpc.qp/1; - for stdin)")
      ->type_name("FILE.qp")
      ->required();
  qp_solve_cmd
      ->add_option("--solver", qp_solve.solver,
                   std::string(gpmpc::cli::kQpSolvers) +
                       " (default: dense for a dense file, riccati for a stage file)")
      ->type_name("NAME");
  qp_solve_cmd
      ->add_option("--warm", qp_solve.warm,
                   "Warm-start active set, as the \"active\" of an earlier solve with the same "
                   "solver: a character per bound, '/', a character per row (. l u)")
      ->type_name("ACTIVE");

  // CLI11 would call an unknown subcommand an unexpected argument after "a subcommand is
  // required"; name it instead.
  const auto named = [&](CLI::App* sub) { return sub->check_name(argv[1]); };
  if (argc > 1 && argv[1][0] != '-' && app.get_subcommands(named).empty()) {
    report(std::string("unknown subcommand '") + argv[1] +
           "' (expected fit, predict, moments or qp; see 'gpmpc --help')");
    return kExitInput;
  }

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version are "errors" with a success status: print them as CLI11 does.
    if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);
    std::string where = "gpmpc";
    for (const CLI::App* sub : app.get_subcommands()) where += " " + sub->get_name();
    report(std::string(e.what()) + " (see '" + where + " --help')");
    return kExitInput;
  }

  try {
    if (*fit_cmd) return run_fit(fit);
    if (*predict_cmd) return run_predict(predict);
    if (*moments_cmd) return run_moments(moments);
    if (*qp_solve_cmd) return gpmpc::cli::run_qp_solve(qp_solve);
  } catch (const InputError& e) {
    report(e.what());
    return kExitInput;
  } catch (const std::exception& e) {
    report(e.what());
    return kExitFailure;
  }
  report("no subcommand given (see 'gpmpc --help')");
  return kExitInput;
}

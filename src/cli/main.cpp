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

#include "common.hpp"
#include "csv.hpp"
#include "fit.hpp"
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
using gpmpc::cli::fraction;
using gpmpc::cli::InputError;
using gpmpc::cli::integer_at_least;
using gpmpc::cli::matrix_json;
using gpmpc::cli::non_negative;
using gpmpc::cli::ordered_json;
using gpmpc::cli::positive;
using gpmpc::cli::vector_json;

constexpr int kExitInput = 2;
constexpr int kExitFailure = 1;

// ---------------------------------------------------------------------------------------------
// Arguments of each subcommand, filled by CLI11.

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

gpmpc::MomentMethod parse_method(const std::string& name) {
  if (name == "exact") return gpmpc::MomentMethod::exact;
  if (name == "taylor") return gpmpc::MomentMethod::taylor;
  if (name == "mean") return gpmpc::MomentMethod::mean_equivalent;
  throw InputError("--method: unknown method '" + name + "' (expected exact, taylor or mean)");
}

// ---------------------------------------------------------------------------------------------
// Subcommands.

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

  gpmpc::cli::FitArgs fit;
  CLI::App* fit_cmd = gpmpc::cli::add_fit_command(app, fit);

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
    if (*fit_cmd) return gpmpc::cli::run_fit(fit);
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

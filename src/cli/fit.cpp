// `gpmpc fit` (docs/cli.md, "fit").
#include "fit.hpp"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "common.hpp"
#include "csv.hpp"
#include "gpmpc/gp/model_file.hpp"

namespace gpmpc::cli {
namespace {

// The fit's report as one JSON object: per output its column, hyperparameters, dictionary
// size and what it kept, duplicates merged, floors and log likelihood.
ordered_json fit_report_json(const FitReport& report, const std::vector<std::string>& output_names,
                             const std::vector<std::string>& input_names, Index rows,
                             const std::string& model_path) {
  ordered_json result;
  result["rows"] = rows;
  result["inputs"] = input_names;
  result["outputs"] = ordered_json::array();
  for (std::size_t k = 0; k < report.outputs.size(); ++k) {
    const OutputFitReport& o = report.outputs[k];
    ordered_json j;
    j["name"] = output_names[k];
    j["signal_std"] = o.hyperparameters.signal_std;
    j["lengthscales"] = vector_json(o.hyperparameters.lengthscales);
    j["noise_std"] = o.hyperparameters.noise_std;
    j["log_marginal_likelihood"] = o.log_marginal_likelihood;
    j["points_used"] = o.points_used;
    j["duplicates_merged"] = o.duplicates_merged;
    j["dictionary_size"] = o.dictionary_size;
    j["dictionary_stop"] = to_string(o.dictionary_stop);
    j["rows_rmse"] = o.rows_rmse;
    j["held_out"] = o.held_out;
    j["reference_size"] = o.reference_size;
    j["reference_gap"] = o.reference_gap;
    j["reference_std"] = o.reference_std;
    j["gram_condition"] = o.gram_condition;
    const std::string warning = accuracy_warning(o);
    j["warning"] = warning.empty() ? ordered_json() : ordered_json(warning);
    j["signal_std_floor"] = o.signal_std_floor;
    j["noise_std_floor"] = o.noise_std_floor;
    result["outputs"].push_back(j);
  }
  result["model"] = model_path;
  return result;
}

// FitSettings::sparse from --sparse, --inducing and --optimize-inducing.
FitSettings settings_of(const FitArgs& args) {
  FitSettings options = args.options;
  if (args.sparse.empty()) {
    if (args.optimize_inducing)
      throw InputError("--optimize-inducing: only with --sparse vfe|fitc");
    if (args.inducing != 0) throw InputError("--inducing: only with --sparse vfe|fitc");
    return options;
  }
  SparseFitSettings sparse;
  if (args.inducing != 0) sparse.inducing = args.inducing;
  try {
    sparse.approximation = parse_sparse_approximation(args.sparse);
  } catch (const std::invalid_argument&) {
    throw InputError("--sparse: unknown approximation '" + args.sparse +
                     "' (expected vfe or fitc)");
  }
  sparse.optimize_inducing = args.optimize_inducing;
  options.sparse = sparse;
  return options;
}

}  // namespace

CLI::App* add_fit_command(CLI::App& app, FitArgs& args) {
  CLI::App* fit_cmd = app.add_subcommand(
      "fit", "Train one GP per output column on CSV data and write a gpmpc.gp/1 model file.");
  fit_cmd->add_option("--data", args.data, "CSV file with a header row of column names")
      ->type_name("FILE")
      ->required();
  fit_cmd
      ->add_option("--inputs", args.inputs,
                   "Input columns, comma-separated names (or 0-based indices)")
      ->type_name("COLS")
      ->required();
  fit_cmd
      ->add_option("--outputs", args.outputs,
                   "Output columns, comma-separated names (or 0-based indices)")
      ->type_name("COLS")
      ->required();
  fit_cmd->add_option("-o,--out", args.model_out, "Model file to write (gpmpc.gp/1 JSON)")
      ->type_name("FILE")
      ->required();
  fit_cmd
      ->add_option("--max-dictionary", args.options.dictionary.max_size,
                   "Most dictionary points per output")
      ->type_name("N>=1")
      ->check(integer_at_least(1))
      ->capture_default_str();
  fit_cmd
      ->add_option("--tolerance", args.options.dictionary.accuracy_tolerance,
                   "Stop adding dictionary points once, over the points left out, the mean "
                   "squared gap between the dictionary GP's mean and the all-points GP's is at "
                   "most this multiple of the all-points GP's variance (0: every point up to "
                   "--max-dictionary)")
      ->type_name("TOL>=0")
      ->check(non_negative())
      ->capture_default_str();
  fit_cmd
      ->add_option("--threshold", args.options.dictionary.variance_threshold,
                   "And not before the largest posterior variance is below this fraction of the "
                   "prior variance (1: no such condition; 0: every point up to --max-dictionary)")
      ->type_name("T in [0,1]")
      ->check(fraction())
      ->capture_default_str();
  fit_cmd
      ->add_option("--time-budget", args.options.dictionary.time_budget,
                   "Stop adding dictionary points after this many seconds")
      ->type_name("SECONDS>0")
      ->check(positive())
      ->capture_default_str();
  fit_cmd
      ->add_option("--restarts", args.options.training.restarts,
                   "Extra random starts of the hyperparameter optimisation")
      ->type_name("R>=0")
      ->check(integer_at_least(0))
      ->capture_default_str();
  fit_cmd->add_option("--seed", args.options.training.seed, "Seed of the restarts and subset")
      ->type_name("S>=0")
      ->check(integer_at_least(0))
      ->capture_default_str();
  fit_cmd
      ->add_option("--max-points", args.options.training.max_points,
                   "Train the hyperparameters on a random subset of at most this many points")
      ->type_name("M>=1")
      ->check(integer_at_least(1))
      ->capture_default_str();
  fit_cmd
      ->add_option("--min-signal-std", args.options.training.min_signal_std,
                   "Floor of every output's signal_std (0: none; needed to fit a target that is "
                   "zero in every row)")
      ->type_name("S>=0")
      ->check(non_negative())
      ->capture_default_str();
  fit_cmd->add_flag(
      "--json", args.json,
      "Print the fit's report (hyperparameters, dictionary sizes and what they kept, "
      "repeated rows merged, log likelihood per output) as one JSON object instead of the summary");
  fit_cmd->add_flag("--progress", args.progress,
                    "Show a progress line per output on stderr even when it is not a terminal");
  fit_cmd
      ->add_option("--sparse", args.sparse,
                   "Fit a sparse GP on inducing inputs, trained on every row, instead of a "
                   "dictionary: vfe (variational free energy) or fitc")
      ->type_name("vfe|fitc");
  fit_cmd
      ->add_option("--inducing", args.inducing,
                   "Inducing inputs per output with --sparse (default " +
                       std::to_string(SparseFitSettings{}.inducing) + ")")
      ->type_name("M>=1")
      ->check(integer_at_least(1));
  fit_cmd->add_flag("--optimize-inducing", args.optimize_inducing,
                    "With --sparse, train the inducing inputs too (slower)");
  return fit_cmd;
}

int run_fit(const FitArgs& args) {
  const CsvTable table = read_csv(args.data);
  const std::vector<Index> in = resolve_columns(table, args.inputs, "--inputs");
  const std::vector<Index> out = resolve_columns(table, args.outputs, "--outputs");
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
  RowMatrixX<double> x(n, static_cast<Index>(in.size()));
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

  FitSettings options = settings_of(args);
  // Scripts capture stderr and expect one error line there: progress only for a person at a
  // terminal, or when asked for.
  if (args.progress || ::isatty(::fileno(stderr)))
    options.progress = [&](const FitProgress& p) {
      if (p.stage == FitProgress::Stage::started)
        std::cerr << "fitting output " << p.output + 1 << "/" << p.outputs << " ("
                  << output_names[std::size_t(p.output)] << ") ..." << std::endl;
    };
  GpModel model;
  FitReport report;
  try {
    model = fit_model(x, y, options, &report);
  } catch (const TrainingDataError& e) {  // one column cannot be fitted: name it
    const bool input = e.role() == TrainingDataError::Role::input;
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
    const OutputFitReport& o = report.outputs[k];
    const auto& h = o.hyperparameters;
    summary << "  " << output_names[k] << ": signal_std " << h.signal_std << ", noise_std "
            << h.noise_std << ", lengthscales [";
    for (Index d = 0; d < h.lengthscales.size(); ++d)
      summary << (d ? ", " : "") << h.lengthscales[d];
    if (o.dictionary_stop == DictionaryStop::inducing_points)
      summary << "], sparse GP on " << o.dictionary_size << " inducing inputs and all " << n
              << " points";
    else
      summary << "], dictionary " << o.dictionary_size << " of " << n << " points";
    if (o.duplicates_merged > 0) summary << " (" << o.duplicates_merged << " repeated rows merged)";
    summary << "\n    RMSE on the rows " << o.rows_rmse;
    if (o.held_out > 0)
      summary << "; on " << o.held_out << " held-out points " << o.reference_gap
              << " (RMS) from the mean of the GP on " << o.reference_size
              << " points, whose std there is " << o.reference_std;
    summary << (o.dictionary_stop == DictionaryStop::inducing_points ? "; cond(Kuu) "
                                                                     : "; cond(K) ")
            << o.gram_condition << "\n";
    // One line per output on stderr, in both modes: a script reading --json sees it too.
    const std::string warning = accuracy_warning(o);
    if (!warning.empty())
      std::cerr << "gpmpc fit: warning: output '" << output_names[k] << "': " << warning << "\n";
  }

  try {
    save_model(model, args.model_out);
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

}  // namespace gpmpc::cli

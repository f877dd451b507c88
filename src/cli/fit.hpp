// `gpmpc fit`: train one GP (a dictionary or a sparse GP) per output column of a CSV file and
// write the model file (docs/cli.md).
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "gpmpc/gp/fit.hpp"

namespace gpmpc::cli {

/// Arguments of `gpmpc fit`, filled by CLI11.
struct FitArgs {
  std::string data, inputs, outputs, model_out;
  FitSettings options;  // its defaults are the library's, and the help shows them
  std::string sparse;   // empty: a dictionary; "vfe" or "fitc": a sparse GP
  Index inducing = 0;   // with --sparse: M per output (0: not given, the library's default)
  bool optimize_inducing = false;
  bool json = false;      // the report as JSON on stdout instead of the summary
  bool progress = false;  // progress lines on stderr even when it is not a terminal
};

/// Adds the subcommand `fit` to `app`, its options written into `args`.
CLI::App* add_fit_command(CLI::App& app, FitArgs& args);

/// Fits, writes the model and prints the summary (or the report as JSON); returns the exit
/// status. \throws InputError for unusable data, options or paths.
int run_fit(const FitArgs& args);

}  // namespace gpmpc::cli

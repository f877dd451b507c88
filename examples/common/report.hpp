/// \file
/// What every example reports: one row per controller of a closed-loop comparison, printed as
/// a table, written as `summary.json`, and a progress line while a controller runs.
#pragma once

#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "gpmpc/sim/closed_loop.hpp"

namespace gpmpc::examples {

/// One controller's closed-loop run.
struct ControllerRun {
  std::string name;                     ///< e.g. "LPV-EM"
  ClosedLoopResult result;              ///< log and metrics (sim/closed_loop.hpp)
  double offline_time_s = 0;            ///< model construction before the loop (data, training)
  std::map<std::string, double> extra;  ///< further figures, written to the JSON as they are
};

/// A comparison: the runs of one example, and which run the others are compared with.
struct Summary {
  std::string example;   ///< "vanderpol", "qarm"
  std::string baseline;  ///< name of the run the relative differences refer to
  std::vector<ControllerRun> runs;
  std::map<std::string, double> figures;  ///< example-wide figures (e.g. model mismatch)

  /// The run called `name`, or nullptr.
  const ControllerRun* find(const std::string& name) const;
  /// (e − e_baseline) / e_baseline of the max tracking error; NaN without a baseline run.
  double relative_tracking_difference(const ControllerRun& run) const;
};

/// The terminal table: per controller the max tracking error, its relative difference to the
/// baseline, iterations mean ± std, time per input mean and max, QP and simulation time per
/// input, the number of steps on which the controller fell back, and the number on which it
/// did not converge (an applied, regular input of an iteration stopped at its limit).
void print_summary_table(std::ostream& os, const Summary& summary);

/// Writes `summary.json`:
/// `{"example": …, "baseline": …, "figures": {…}, "controllers": [{"name": …,
///   "tracking_error_max": …, "tracking_error_relative_to_baseline": …,
///   "time_per_input_mean_s": …, "time_per_input_max_s": …, "time_per_input_p99_s": …,
///   "iterations_mean": …, "iterations_std": …, "qp_time_mean_s": …, "simulation_time_mean_s": …,
///   "offline_time_s": …, "steps": …, "controller_failures": …, "rejected_inputs": …,
///   "not_converged_steps": …, …extra}]}`.
/// A figure that is not finite is written as null (JSON has no NaN).
/// \throws std::runtime_error if the file cannot be written.
void write_summary_json(const std::string& path, const Summary& summary);

/// A progress line on stderr for a run of `steps` steps: rewritten in place on a terminal,
/// otherwise printed at every quarter of the run (so logs stay short).
ProgressCallback progress_line(std::string name, Index steps);

/// Runs an example's plotting script on its output folder with the Python that has Debian's
/// matplotlib (chosen by CMake), and says where the plots are or why there are none.
void run_plot_script(const std::string& script, const std::string& out_dir);

}  // namespace gpmpc::examples

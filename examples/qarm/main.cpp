// The QArm example (the paper's §5.1): generates the training data on the true arm, fits the
// three GPs, runs LTI-Oracle, LTI, NL-Taylor, LPV-EM and LPV-EM accelerated in the same closed
// loop, prints Table 1 beside the paper's numbers, and writes summary.json, CSV trajectories,
// the model file and the plots into the output folder.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>

#include "common/program.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "qarm/qarm.hpp"
#include "qarm/qarm_report.hpp"

namespace fs = std::filesystem;
using namespace gpmpc;
using namespace gpmpc::examples;

namespace {

int run(const fs::path& out, qarm::Settings settings, const std::vector<std::string>& controllers,
        bool plots, const qarm::DataSettings& data_options,
        const qarm::GpFitSettings& fit_options) {
  fs::create_directories(out);
  const Index steps = settings.steps;

  const qarm::Mismatch mismatch = qarm::mismatch_measures();
  std::cout << "model mismatch over the joint limits: (39a) max |H - Ho|F/|H|F = "
            << mismatch.mass_matrix << " (paper 0.2249), (39b) max |h - ho|/|h| = " << mismatch.bias
            << " (paper 0.2584)\n";

  // Offline: data on the true arm and the three GPs.
  auto start = std::chrono::steady_clock::now();
  const qarm::TrainingData data = qarm::generate_training_data(data_options);
  const double data_s = seconds_since(start);
  start = std::chrono::steady_clock::now();
  auto model = std::make_shared<const GpModel>(qarm::fit_gp_model(data, fit_options));
  const double fit_s = seconds_since(start);
  const double offline_s = data_s + fit_s;
  save_model(*model, (out / "qarm.gp.json").string());
  qarm::write_training_csv(out / "training.csv", data);
  std::cout << "training data: " << data.inputs.cols() << " samples over " << data.duration_s
            << " s of spline through " << data_options.waypoints << " points (" << data_s
            << " s)\nGPs: hyperparameters on " << fit_options.training_points
            << " points, dictionaries " << model->output(0).size() << ", "
            << model->output(1).size() << ", " << model->output(2).size()
            << " points (paper 200, 30, 100) (" << fit_s << " s)\n";

  const GpSystem gp_system = qarm::make_system(model, settings.threads);
  const GpSystem lti_system = qarm::make_system(nullptr);
  std::vector<qarm::QarmRun> runs;
  Summary summary;
  summary.example = "qarm";
  summary.baseline = "LTI-Oracle";
  summary.figures["sampling_period_s"] = qarm::kSamplingPeriod;
  summary.figures["horizon"] = double(settings.horizon);
  summary.figures["threads"] = double(settings.threads);
  summary.figures["steps"] = double(steps);
  summary.figures["k0"] = double(settings.k0);
  summary.figures["input_probability"] = settings.input_probability;
  summary.figures["joint_limits"] = settings.joint_limits ? 1.0 : 0.0;
  if (settings.joint_limits) summary.figures["state_probability"] = settings.state_probability;
  summary.figures["mismatch_mass_matrix"] = mismatch.mass_matrix;
  summary.figures["mismatch_bias"] = mismatch.bias;
  summary.figures["training_samples"] = double(data.inputs.cols());
  for (Index i = 0; i < 3; ++i)
    summary.figures["dictionary_size_" + std::to_string(i + 1)] = double(model->output(i).size());
  // Sparse GPs on every sample (their sizes above are the inducing inputs): 1 VFE, 2 FITC.
  if (fit_options.sparse) summary.figures["sparse"] = 1.0 + double(*fit_options.sparse);
  summary.figures["offline_data_s"] = data_s;
  summary.figures["offline_fit_s"] = fit_s;
  for (const auto& name : controllers) {
    qarm::QarmRun r =
        qarm::run_controller(name, gp_system, lti_system, settings, progress_line(name, steps));
    // The LTI controllers need no data: their offline time is building the problem (≈ 0).
    r.run.offline_time_s = name.rfind("LTI", 0) == 0 ? 0.0 : offline_s;
    // Measured in both setups: without --joint-limits nothing keeps the arm inside them.
    const qarm::JointLimitViolation violation = qarm::joint_limit_violation(r.run.result.log);
    r.run.extra["constraint_violation_steps"] = double(violation.steps);
    r.run.extra["constraint_violation_max"] = violation.maximum;
    write_csv((out / (name + ".csv")).string(), r.run.result.log);
    qarm::write_end_effector_csv(out / (name + "_end_effector.csv"), r.run.result.log);
    if (!r.scheduling.difference.empty() && name.rfind("LPV", 0) == 0)
      qarm::write_scheduling_csv(out / (name + "_scheduling.csv"), r.scheduling);
    if (r.first_prediction.input_mean.size() > 0) {
      qarm::write_prediction_csv(out / (name + "_prediction.csv"), r.first_prediction);
      r.run.extra["first_prediction_limit_margin"] =
          qarm::prediction_limit_margin(r.first_prediction, 2);
    }
    summary.runs.push_back(r.run);
    runs.push_back(std::move(r));
  }

  std::cout << "\nQArm, " << steps << " steps of Ts = " << qarm::kSamplingPeriod
            << " s, Np = " << settings.horizon << " (times per control input, this machine)\n";
  print_summary_table(std::cout, summary);
  qarm::print_table1(std::cout, runs);
  std::cout << "joint limits ";
  if (settings.joint_limits)
    std::cout << "(soft state chance constraints, px = " << settings.state_probability << ")";
  else
    std::cout << "(not constrained)";
  std::cout << ": measured states outside them, max excursion rad\n";
  for (const auto& r : summary.runs) {
    std::cout << "  " << r.name << ": " << r.extra.at("constraint_violation_steps") << " steps, "
              << r.extra.at("constraint_violation_max");
    if (const auto m = r.extra.find("first_prediction_limit_margin"); m != r.extra.end())
      std::cout << "; prediction at k = 0 (mean ± 2σ) inside them by " << m->second << " rad";
    std::cout << '\n';
  }
  const ControllerRun* acc = summary.find("LPV-EM-acc");
  const ControllerRun* nl = summary.find("NL-Taylor");
  if (acc && nl)
    std::cout << "LPV-EM accelerated is "
              << nl->result.metrics.cycle_time_mean_s / acc->result.metrics.cycle_time_mean_s
              << "x faster than NL-Taylor per input (target >= 10x; paper 1.2x).\n";
  if (acc)
    std::cout << "LPV-EM accelerated mean control cycle "
              << 1e3 * acc->result.metrics.cycle_time_mean_s
              << " ms (target <= 100 ms, real time at Ts = 0.1 s).\n";
  if (const ControllerRun* rti = summary.find("LPV-EM-RTI"))
    std::cout << "LPV-EM-RTI (one QP per step) mean control cycle "
              << 1e3 * rti->result.metrics.cycle_time_mean_s << " ms.\n";
  write_summary_json((out / "summary.json").string(), summary);
  std::cout << "\nsummary: " << (out / "summary.json").string()
            << "\ntrajectories: " << (out / "<controller>.csv").string()
            << ", model: " << (out / "qarm.gp.json").string() << '\n';

  if (plots) run_plot_script(GPMPC_QARM_PLOT_SCRIPT, out.string());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"GP-MPC of a Quanser QArm under computed-torque control (the paper's 5.1)"};
  std::string out = "qarm-results";
  qarm::Settings settings;
  Index& steps = settings.steps;
  std::string controllers = "LTI-Oracle,LTI,NL-Taylor,LPV-EM,LPV-EM-acc,LPV-EM-RTI";
  bool no_plots = false;
  qarm::DataSettings data;
  qarm::GpFitSettings fit;
  app.add_option("-o,--out", out, "output folder (created)")->capture_default_str();
  app.add_option("-n,--steps", steps, "closed-loop steps of 0.1 s")
      ->check(CLI::Range(Index(1), Index(100000)))
      ->capture_default_str();
  app.add_option("-c,--controllers", controllers,
                 "comma-separated subset of LTI-Oracle,LTI,NL-Taylor,LPV-EM,LPV-EM-acc,"
                 "LPV-EM-RTI")
      ->capture_default_str();
  app.add_option("--samples", data.samples, "training samples N")
      ->check(CLI::Range(Index(100), Index(100000)))
      ->capture_default_str();
  app.add_option("--dictionary-threshold", fit.variance_threshold,
                 "stop each dictionary where the posterior variance falls below this fraction "
                 "of the prior's (0: the paper's 200, 30, 100 points; 1e-2: 200, 11, 8)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  std::string sparse;
  app.add_option("--sparse", sparse,
                 "fit the three GPs as sparse GPs on all samples (vfe or fitc) instead of "
                 "dictionaries");
  std::vector<Index> inducing(fit.inducing_sizes.begin(), fit.inducing_sizes.end());
  app.add_option("--inducing", inducing, "with --sparse: inducing inputs of the three GPs")
      ->delimiter(',')
      ->expected(3)
      ->check(CLI::Range(Index(1), Index(100000)))
      ->capture_default_str();
  app.add_option("--training-points", fit.training_points,
                 "subset of the samples for the hyperparameters")
      ->check(CLI::Range(Index(50), Index(100000)))
      ->capture_default_str();
  bool embedding_14 = false;
  app.add_flag("--embedding-14", embedding_14,
               "LPV-EM with the paper's embedding (14), A = df/dw, instead of the mean gradient");
  app.add_option("--input-probability", settings.input_probability,
                 "pu of the tightened input constraints (paper 0.9545)")
      ->check(CLI::Range(0.01, 0.9999))
      ->capture_default_str();
  app.add_flag("--joint-limits", settings.joint_limits,
               "add the arm's position limits as soft state chance constraints (px = "
               "--state-probability) in NL-Taylor and the LPV-EM rows, deterministic in the "
               "LTI rows; without it the paper's setup (no state constraints)");
  app.add_option("--state-probability", settings.state_probability,
                 "px of the joint limits with --joint-limits")
      ->check(CLI::Range(0.01, 0.9999))
      ->capture_default_str();
  app.add_option("--nmpc-iterations", settings.nmpc_max_iterations,
                 "Ipopt iterations per step of NL-Taylor")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  std::string hessian = "gauss-newton";
  app.add_option("--nmpc-hessian", hessian,
                 "NL-Taylor's Hessian: lbfgs (Ipopt's limited memory) or gauss-newton")
      ->check(CLI::IsMember({"lbfgs", "gauss-newton"}))
      ->capture_default_str();
  app.add_option("--nmpc-print-level", settings.nmpc_print_level,
                 "Ipopt's print_level for NL-Taylor (0 silent, 5 per iteration)")
      ->check(CLI::Range(0, 12));
  app.add_option("--threads", settings.threads,
                 "threads sharing the exact moments of the GP predictions (bitwise the "
                 "single-threaded results; 1: single-threaded)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  app.add_flag("--no-plots", no_plots, "do not run the plotting script");
  CLI11_PARSE(app, argc, argv);
  settings.nmpc_hessian =
      hessian == "gauss-newton" ? NmpcHessian::gauss_newton : NmpcHessian::limited_memory;
  settings.em_mean_gradient = !embedding_14;
  try {
    const auto names = comma_separated(controllers);
    const auto& known = qarm::controller_names();
    for (const auto& n : names)
      if (std::find(known.begin(), known.end(), n) == known.end())
        throw std::invalid_argument("unknown controller '" + n + "' in --controllers");
    if (names.empty()) throw std::invalid_argument("--controllers is empty");
    // Keep the paper's density of waypoints (121 for 5000 samples) for other N.
    data.waypoints = 1 + (data.samples * 120) / 5000;
    if (!sparse.empty()) fit.sparse = parse_sparse_approximation(sparse);
    std::copy(inducing.begin(), inducing.end(), fit.inducing_sizes.begin());
    return run(out, settings, names, !no_plots, data, fit);
  } catch (const std::exception& e) {
    std::cerr << "qarm: " << e.what() << '\n';
    return 2;
  }
}

// The pendulum example: logs the plant under an excitation torque, fits the friction GP from
// the log, runs LPV-EM and NL-EM in the same closed loop, prints the comparison, and writes
// summary.json, the CSV files, the model and the plots into the output folder.
#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/program.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "pendulum/pendulum.hpp"

namespace fs = std::filesystem;
using namespace gpmpc;
using namespace gpmpc::examples;

namespace {

// The learned friction beside the truth on a velocity grid: z = −τf(ω)/(m l²) is what g sees.
void write_friction_csv(const fs::path& path, const GpModel& model) {
  std::ofstream csv(path);
  csv << "omega,true_residual,gp_mean,gp_std\n";
  const GpOutput& gp = model.output(0);
  VectorXd work(gp.size()), w(1);
  for (int i = 0; i <= 400; ++i) {
    w[0] = -4.0 + 0.02 * i;
    csv << w[0] << ',' << -pendulum::friction_torque(w[0]) << ',' << gp.mean(w) << ','
        << std::sqrt(gp.variance(w, Noise::exclude, work)) << '\n';
  }
}

int run(const fs::path& out, const pendulum::Settings& settings,
        const std::vector<std::string>& controllers, bool plots) {
  fs::create_directories(out);
  pendulum::write_excitation_log(settings, (out / "log.csv").string());
  const auto start = std::chrono::steady_clock::now();
  const auto model = std::make_shared<const GpModel>(pendulum::fit_friction_model(
      settings, (out / "log.csv").string(), (out / "training.csv").string()));
  const double fit_s = seconds_since(start);
  save_model(*model, (out / "friction.gp.json").string());
  write_friction_csv(out / "friction.csv", *model);

  const GpSystem system = pendulum::make_system(model, settings);
  const MpcProblem problem = pendulum::make_problem(system, settings);
  Summary summary;
  summary.example = "pendulum";
  summary.baseline = "NL-EM";
  summary.figures["sampling_period_s"] = settings.sampling_period;
  summary.figures["horizon"] = double(settings.horizon);
  summary.figures["dictionary_size"] = double(model->output(0).size());
  for (const std::string& name : controllers) {
    ControllerRun run =
        pendulum::run_controller(name, problem, settings, progress_line(name, settings.steps));
    run.offline_time_s = fit_s;
    write_csv((out / (name + ".csv")).string(), run.result.log);
    summary.runs.push_back(std::move(run));
  }
  std::cout << "\nPendulum, " << settings.steps << " steps of Ts = " << settings.sampling_period
            << " s, Np = " << settings.horizon << " (times per input)\n";
  print_summary_table(std::cout, summary);
  write_summary_json((out / "summary.json").string(), summary);
  std::cout << "\nsummary: " << (out / "summary.json").string() << '\n';
  if (plots) run_plot_script(GPMPC_PENDULUM_PLOT_SCRIPT, out.string());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"GP-MPC of a pendulum with unknown joint friction (docs/tutorial.md)"};
  pendulum::Settings settings;
  std::string out = "pendulum-results";
  std::vector<std::string> controllers = {"LPV-EM", "NL-EM"};
  bool no_plots = false;
  app.add_option("-o,--out", out, "output folder (created)")->capture_default_str();
  app.add_option("-n,--steps", settings.steps, "closed-loop steps of 0.05 s")
      ->check(CLI::Range(Index(1), Index(100000)))
      ->capture_default_str();
  app.add_option("--horizon", settings.horizon, "prediction horizon Np")
      ->check(CLI::Range(Index(1), Index(1000)))
      ->capture_default_str();
  app.add_option("-c,--controllers", controllers, "LPV-EM and/or NL-EM")
      ->delimiter(',')
      ->check(CLI::IsMember({"LPV-EM", "NL-EM"}))
      ->capture_default_str();
  app.add_flag("--no-plots", no_plots, "do not run the plotting script");
  CLI11_PARSE(app, argc, argv);
  try {
    return run(out, settings, controllers, !no_plots);
  } catch (const std::exception& e) {
    std::cerr << "pendulum: " << e.what() << '\n';
    return 2;
  }
}

// The Van der Pol example (the paper's §5.2): fits the friction GP, runs LPV-EM, NL-EM,
// NL-Taylor, LPV-Taylor, LPV-EM-14 and LPV-EM-RTI in the same closed loop, prints the
// comparison, and writes summary.json, CSV trajectories, the model file and the plots into the
// output folder.
#include <CLI/CLI.hpp>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>

#include "common/program.hpp"
#include "gpmpc/gp/model_file.hpp"
#include "vanderpol/vanderpol.hpp"

namespace fs = std::filesystem;
using namespace gpmpc;
using namespace gpmpc::examples;

namespace {

// The friction curve beside the GP: true gd, GP mean and standard deviation (latent and with
// the noise of the samples) on a velocity grid; and the training samples.
void write_friction_csv(const fs::path& dir, const GpModel& model,
                        const vanderpol::TrainingData& data) {
  std::ofstream grid(dir / "friction.csv");
  grid << "velocity,friction,gp_mean,gp_std,gp_std_with_noise\n";
  const GpOutput& gp = model.output(0);
  VectorXd work(gp.size()), w(1);
  for (int i = 0; i <= 600; ++i) {
    w[0] = -3.0 + 0.01 * i;
    grid << w[0] << ',' << vanderpol::friction(w[0]) << ',' << gp.mean(w) << ','
         << std::sqrt(gp.variance(w, Noise::exclude, work)) << ','
         << std::sqrt(gp.variance(w, Noise::include, work)) << '\n';
  }
  std::ofstream samples(dir / "training.csv");
  samples << "velocity,target\n";
  for (Index j = 0; j < data.velocity.size(); ++j)
    samples << data.velocity[j] << ',' << data.target[j] << '\n';
}

int run(const fs::path& out, vanderpol::Settings settings,
        const std::vector<std::string>& controllers, bool plots) {
  fs::create_directories(out);
  const Index steps = settings.steps;

  // Offline: data and the friction GP.
  const auto start = std::chrono::steady_clock::now();
  const auto data = vanderpol::make_training_data(settings.training_points, settings.noise_variance,
                                                  settings.seed);
  auto model = std::make_shared<const GpModel>(vanderpol::fit_friction_model(data));
  const double offline_s = seconds_since(start);
  save_model(*model, (out / "friction.gp.json").string());
  write_friction_csv(out, *model, data);
  const auto& hyper = model->output(0).hyperparameters();
  std::cout << "friction GP: " << data.velocity.size()
            << " samples, sigma_g = " << std::sqrt(hyper.signal_variance())
            << ", lengthscale = " << hyper.lengthscales[0]
            << ", sigma_v = " << std::sqrt(hyper.noise_variance())
            << " (true noise std 0.6), fitted in " << 1e3 * offline_s << " ms\n";

  const GpSystem system = vanderpol::make_system(model, settings.sampling_period);
  const MpcProblem problem = vanderpol::make_problem(system, settings);

  Summary summary;
  summary.example = "vanderpol";
  summary.baseline = "NL-EM";
  summary.figures["sampling_period_s"] = settings.sampling_period;
  summary.figures["horizon"] = double(settings.horizon);
  summary.figures["steps"] = double(steps);
  summary.figures["training_points"] = double(data.velocity.size());
  summary.figures["variance_cost"] = settings.variance_cost ? 1.0 : 0.0;
  for (const auto& name : controllers) {
    ControllerRun run =
        vanderpol::run_controller(name, problem, settings, progress_line(name, steps));
    run.offline_time_s = offline_s;
    write_csv((out / (name + ".csv")).string(), run.result.log);
    summary.runs.push_back(std::move(run));
  }

  std::cout << "\nVan der Pol, " << steps << " steps of Ts = " << settings.sampling_period
            << " s, Np = " << settings.horizon << ", trace terms "
            << (settings.variance_cost ? "in" : "not in") << " the cost (times per input)\n";
  print_summary_table(std::cout, summary);
  if (const ControllerRun* lpv = summary.find("LPV-EM"), *nl = summary.find("NL-EM"); lpv && nl)
    std::cout << "LPV-EM is "
              << nl->result.metrics.cycle_time_mean_s / lpv->result.metrics.cycle_time_mean_s
              << "x faster than NL-EM per input.\n";
  write_summary_json((out / "summary.json").string(), summary);
  std::cout << "\nsummary: " << (out / "summary.json").string()
            << "\ntrajectories: " << (out / "<controller>.csv").string()
            << ", model: " << (out / "friction.gp.json").string() << '\n';

  if (plots) run_plot_script(GPMPC_VANDERPOL_PLOT_SCRIPT, out.string());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"GP-MPC of a Van der Pol oscillator with unknown friction (the paper's 5.2)"};
  std::string out = "vanderpol-results";
  Index steps = 700;
  Index horizon = vanderpol::Settings{}.horizon;
  std::string controllers = "LPV-EM,NL-EM,NL-Taylor,LPV-Taylor,LPV-EM-14,LPV-EM-RTI";
  bool no_plots = false, variance_cost = false;
  app.add_option("-o,--out", out, "output folder (created)")->capture_default_str();
  app.add_option("-n,--steps", steps, "closed-loop steps of 0.02 s")
      ->check(CLI::Range(Index(1), Index(100000)))
      ->capture_default_str();
  app.add_option("--horizon", horizon, "prediction horizon Np")
      ->check(CLI::Range(Index(1), Index(1000)))
      ->capture_default_str();
  app.add_option("-c,--controllers", controllers,
                 "comma-separated subset of LPV-EM,NL-EM,NL-Taylor,LPV-Taylor,LPV-EM-14,"
                 "LPV-EM-RTI")
      ->capture_default_str();
  app.add_flag("--no-plots", no_plots, "do not run the plotting script");
  app.add_flag("--variance-cost", variance_cost,
               "include the trace terms of (20) in the cost (the LPV QP leaves them out)");
  CLI11_PARSE(app, argc, argv);
  try {
    const auto names = comma_separated(controllers);
    for (const auto& n : names) {
      const auto& known = vanderpol::controller_names();
      if (std::find(known.begin(), known.end(), n) == known.end())
        throw std::invalid_argument("unknown controller '" + n + "' in --controllers");
    }
    if (names.empty()) throw std::invalid_argument("--controllers is empty");
    vanderpol::Settings settings;
    settings.steps = steps;
    settings.horizon = horizon;
    settings.variance_cost = variance_cost;
    return run(out, settings, names, !no_plots);
  } catch (const std::exception& e) {
    std::cerr << "vanderpol: " << e.what() << '\n';
    return 2;
  }
}

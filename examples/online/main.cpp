// Learning in the loop on the Van der Pol example: LPV-EM with the offline-trained friction GP
// beside LPV-EM with a GP that starts from 3 samples and learns from the closed loop, over
// several periods of the reference. Prints the comparison and the error of the first and the
// last period, and writes summary.json, the CSV files and the plots into the output folder.
#include <CLI/CLI.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "common/program.hpp"
#include "gpmpc/gp/fit.hpp"
#include "online/online.hpp"

namespace fs = std::filesystem;
using namespace gpmpc;
using namespace gpmpc::examples;

namespace {

// The friction curve of one GP beside the truth on a velocity grid: rows
// `<lead>velocity,friction,gp_mean,gp_std` with the latent standard deviation.
void write_friction_rows(std::ostream& os, const GpOutput& gp, const std::string& lead) {
  VectorXd work(gp.capacity()), w(1);
  for (int i = 0; i <= 600; ++i) {
    w[0] = -3.0 + 0.01 * i;
    os << lead << w[0] << ',' << vanderpol::friction(w[0]) << ',' << gp.mean(w) << ','
       << std::sqrt(gp.variance(w, Noise::exclude, work.head(gp.size()))) << '\n';
  }
}

// A GP output's dictionary in the units of the friction: (velocity, target) per point.
void write_dictionary_rows(std::ostream& os, const GpOutput& gp, const std::string& lead) {
  const auto& x = gp.inputs();
  const auto& z = gp.targets();  // normalised: z = (y − m)/s
  for (Index t = 0; t < gp.size(); ++t)
    os << lead << x(t, 0) << ',' << gp.prior_mean() + gp.output_scale() * z[t] << '\n';
}

void write_learning_csv(const fs::path& path, const online::OnlineRun& run, double ts) {
  std::ofstream f(path);
  // status: the SampleStatus of the step's sample as its enumerator's index (0 admitted,
  // 1 not_informative, 2 not_finite, 3 outlier, 4 not_positive_definite), −1 at k = 0.
  f << "k,t,update_time_s,time_per_input_s,dictionary_size,status,admitted,evicted,"
       "not_informative,not_finite,outliers,refused\n";
  f << std::setprecision(10);
  for (std::size_t k = 0; k < run.update_time_s.size(); ++k) {
    const SampleCounters& c = run.counters[k];
    f << k << ',' << ts * double(k) << ',' << run.update_time_s[k] << ','
      << run.run.result.log.total_time_s[k] << ',' << run.dictionary_size[k] << ','
      << (run.learned[k] ? static_cast<int>(run.status[k]) : -1) << ',' << c.admitted << ','
      << c.evicted << ',' << c.not_informative << ',' << c.not_finite << ',' << c.outliers << ','
      << c.refused << '\n';
  }
  if (!f) throw std::runtime_error("cannot write " + path.string());
}

void write_friction_csvs(const fs::path& dir, const online::OnlineRun& run, const GpOutput& offline,
                         double ts) {
  std::ofstream grid(dir / "friction_snapshots.csv"), dict(dir / "dictionary_snapshots.csv");
  grid << "step,t,velocity,friction,gp_mean,gp_std\n";
  dict << "step,t,velocity,target\n";
  for (const auto& snap : run.snapshots) {
    std::ostringstream lead;
    lead << snap.step << ',' << ts * double(snap.step) << ',';
    write_friction_rows(grid, snap.gp, lead.str());
    write_dictionary_rows(dict, snap.gp, lead.str());
  }
  std::ofstream off(dir / "friction_offline.csv");
  off << "velocity,friction,gp_mean,gp_std\n";
  write_friction_rows(off, offline, "");
  if (!grid || !dict || !off) throw std::runtime_error("cannot write the friction CSV files");
}

int run(const fs::path& out, const online::Settings& settings, bool plots) {
  fs::create_directories(out);
  const Index steps = online::total_steps(settings), period = online::steps_per_period(settings);
  const double ts = settings.vanderpol.sampling_period;

  Summary summary;
  summary.example = "online";
  summary.baseline = online::kOfflineName;
  summary.figures["sampling_period_s"] = ts;
  summary.figures["horizon"] = double(settings.vanderpol.horizon);
  summary.figures["steps"] = double(steps);
  summary.figures["periods"] = double(settings.periods);
  summary.figures["steps_per_period"] = double(period);
  summary.figures["training_points_offline"] = double(settings.vanderpol.training_points);
  summary.figures["training_points_online_start"] = double(settings.start_points);

  ControllerRun offline = online::run_offline(settings, progress_line(online::kOfflineName, steps));
  online::OnlineRun learning =
      online::run_online(settings, progress_line(online::kOnlineName, steps));

  const auto& hyper = learning.snapshots.front().gp.hyperparameters();
  std::cout << "online GP: starts from " << learning.start.velocity.size()
            << " samples, sigma_g = " << std::sqrt(hyper.signal_variance())
            << ", lengthscale = " << hyper.lengthscales[0]
            << ", sigma_v = " << std::sqrt(hyper.noise_variance())
            << (settings.retraining.period > 0 ? " (re-trained in the background)"
                                               : " (fixed from then on)")
            << ", budget " << settings.budget.budget << " points\n";

  // The offline model for the friction plot: the same fit run_offline() made.
  const auto& v = settings.vanderpol;
  const GpModel offline_model = vanderpol::fit_friction_model(
      vanderpol::make_training_data(v.training_points, v.noise_variance, v.seed));
  const auto& h = offline_model.output(0).hyperparameters();
  std::cout << "offline GP: " << v.training_points
            << " samples, sigma_g = " << std::sqrt(h.signal_variance())
            << ", lengthscale = " << h.lengthscales[0]
            << ", sigma_v = " << std::sqrt(h.noise_variance()) << '\n';

  write_csv((out / (offline.name + ".csv")).string(), offline.result.log);
  write_csv((out / (learning.run.name + ".csv")).string(), learning.run.result.log);
  write_learning_csv(out / "learning.csv", learning, ts);
  write_friction_csvs(out, learning, offline_model.output(0), ts);
  {
    std::ofstream f(out / "start_samples.csv");
    f << "velocity,target\n";
    for (Index j = 0; j < learning.start.velocity.size(); ++j)
      f << learning.start.velocity[j] << ',' << learning.start.target[j] << '\n';
  }
  summary.runs.push_back(std::move(offline));
  summary.runs.push_back(learning.run);

  std::cout << "\nVan der Pol, learning in the loop: " << settings.periods << " periods of "
            << online::kReferencePeriod << " s (" << steps << " steps of Ts = " << ts
            << " s), Np = " << settings.vanderpol.horizon
            << " (times per input; the online row's include its update)\n";
  print_summary_table(std::cout, summary);
  std::cout << "\nper period, first / last: max |r - x|, rms |r - x|; friction error max "
               "|mu - gd| over the velocities visited:\n";
  for (const auto& r : summary.runs) {
    const auto& e = r.extra;
    std::cout << "  " << std::left << std::setw(14) << r.name << std::right
              << e.at("tracking_error_max_first_period") << " / "
              << e.at("tracking_error_max_last_period") << ", "
              << e.at("tracking_error_rms_first_period") << " / "
              << e.at("tracking_error_rms_last_period") << "; friction error ";
    if (e.count("friction_error_max_start"))
      std::cout << e.at("friction_error_max_start") << " -> ";
    std::cout << e.at("friction_error_max") << '\n';
  }
  const auto& x = learning.run.extra;
  std::cout << "online GP: dictionary " << x.at("dictionary_size_start") << " -> "
            << x.at("dictionary_size_final") << " points (budget " << x.at("dictionary_budget")
            << "); update " << 1e3 * x.at("update_time_mean_s") << " ms mean, "
            << 1e3 * x.at("update_time_max_s") << " ms max; samples " << x.at("samples_offered")
            << " offered, " << x.at("samples_admitted") << " admitted, " << x.at("samples_evicted")
            << " evicted, " << x.at("samples_not_informative") << " not informative, "
            << x.at("samples_rejected") << " rejected (" << x.at("samples_outliers")
            << " outliers, " << x.at("samples_not_finite") << " not finite, "
            << x.at("samples_refused") << " refused)\n";

  write_summary_json((out / "summary.json").string(), summary);
  std::cout << "\nsummary: " << (out / "summary.json").string()
            << "\ntrajectories: " << (out / "<controller>.csv").string()
            << ", learner: " << (out / "learning.csv").string() << '\n';
  if (plots) run_plot_script(GPMPC_ONLINE_PLOT_SCRIPT, out.string());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "GP-MPC of the Van der Pol oscillator with a friction GP learned in the closed loop, "
      "beside the offline-trained one"};
  std::string out = "online-results";
  online::Settings settings;
  bool no_plots = false;
  app.add_option("-o,--out", out, "output folder (created)")->capture_default_str();
  app.add_option("-p,--periods", settings.periods, "periods of the 7 s reference")
      ->check(CLI::Range(Index(1), Index(1000)))
      ->capture_default_str();
  app.add_option("--budget", settings.budget.budget, "dictionary points the online GP keeps")
      ->check(CLI::Range(Index(3), Index(10000)))
      ->capture_default_str();
  app.add_option("--start-noise-std", settings.start_noise_std,
                 "floor of the start GP's noise sigma_v (the samples' noise)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--variance-threshold", settings.budget.variance_threshold,
                 "admit a sample where the latent variance exceeds this fraction of the prior's")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  app.add_option("--error-threshold", settings.budget.error_threshold,
                 "admit a sample whose error exceeds this many predictive standard deviations")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--outlier-threshold", settings.budget.outlier_threshold,
                 "reject a sample whose error exceeds this many predictive standard deviations")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--retrain-period", settings.retraining.period,
                 "steps between re-trainings of the hyperparameters in the background (0: off)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--retrain-window", settings.retraining.window,
                 "recent transitions a re-training uses")
      ->check(CLI::Range(Index(2), Index(100000)))
      ->capture_default_str();
  app.add_flag("--no-plots", no_plots, "do not run the plotting script");
  CLI11_PARSE(app, argc, argv);
  try {
    return run(out, settings, !no_plots);
  } catch (const std::exception& e) {
    std::cerr << "online: " << e.what() << '\n';
    return 2;
  }
}

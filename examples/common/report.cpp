#include "common/report.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <stdexcept>

namespace gpmpc::examples {

const ControllerRun* Summary::find(const std::string& name) const {
  for (const auto& run : runs)
    if (run.name == name) return &run;
  return nullptr;
}

double Summary::relative_tracking_difference(const ControllerRun& run) const {
  const ControllerRun* base = find(baseline);
  if (base == nullptr) return std::numeric_limits<double>::quiet_NaN();
  const double e0 = base->result.metrics.tracking_error_max;
  return (run.result.metrics.tracking_error_max - e0) / e0;
}

namespace {

std::string fixed(double v, int digits) {
  if (!std::isfinite(v)) return "-";
  std::ostringstream s;
  s << std::fixed << std::setprecision(digits) << v;
  return s.str();
}

std::string milliseconds(double seconds) {
  if (!std::isfinite(seconds)) return "-";
  // Three significant digits at any scale: 0.0412, 0.512, 41.2, 1120.
  std::ostringstream s;
  const double ms = 1e3 * seconds;
  s << std::fixed
    << std::setprecision(ms < 0.1   ? 4
                         : ms < 1   ? 3
                         : ms < 10  ? 2
                         : ms < 100 ? 1
                                    : 0)
    << ms;
  return s.str();
}

// JSON has no NaN or infinity: such a figure is written as null.
nlohmann::json number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace

void print_summary_table(std::ostream& os, const Summary& summary) {
  const std::vector<std::string> head = {"controller",   "max |r-Cx|", "vs " + summary.baseline,
                                         "iterations",   "ms/input",   "max ms",
                                         "QP ms",        "sim ms",     "fallbacks",
                                         "not converged"};
  std::vector<std::vector<std::string>> rows;
  for (const auto& run : summary.runs) {
    const ClosedLoopMetrics& m = run.result.metrics;
    const double rel = summary.relative_tracking_difference(run);
    rows.push_back({run.name, fixed(m.tracking_error_max, 4),
                    std::isfinite(rel) ? (rel >= 0 ? "+" : "") + fixed(100 * rel, 2) + " %" : "-",
                    fixed(m.iterations_mean, 2) + " ± " + fixed(m.iterations_std, 2),
                    milliseconds(m.cycle_time_mean_s), milliseconds(m.cycle_time_max_s),
                    milliseconds(m.qp_time_mean_s), milliseconds(m.simulation_time_mean_s),
                    std::to_string(m.controller_failures) + "/" + std::to_string(m.steps),
                    std::to_string(m.not_converged_steps) + "/" + std::to_string(m.steps)});
  }
  std::vector<std::size_t> width(head.size());
  // Column widths in characters; "±" counts as one (it is two bytes in UTF-8).
  auto length = [](const std::string& s) {
    std::size_t n = 0;
    for (unsigned char c : s) n += (c & 0xC0) != 0x80;
    return n;
  };
  for (std::size_t c = 0; c < head.size(); ++c) {
    width[c] = length(head[c]);
    for (const auto& r : rows) width[c] = std::max(width[c], length(r[c]));
  }
  auto print_row = [&](const std::vector<std::string>& r) {
    for (std::size_t c = 0; c < r.size(); ++c) {
      const std::string pad(width[c] - length(r[c]), ' ');
      os << (c == 0 ? r[c] + pad : pad + r[c]) << (c + 1 < r.size() ? "  " : "\n");
    }
  };
  print_row(head);
  std::size_t total = 2 * (head.size() - 1);
  for (auto w : width) total += w;
  os << std::string(total, '-') << '\n';
  for (const auto& r : rows) print_row(r);
}

void write_summary_json(const std::string& path, const Summary& summary) {
  nlohmann::json doc;
  doc["example"] = summary.example;
  doc["baseline"] = summary.baseline;
  nlohmann::json figures = nlohmann::json::object();
  for (const auto& [key, value] : summary.figures) figures[key] = number(value);
  doc["figures"] = figures;
  doc["controllers"] = nlohmann::json::array();
  for (const auto& run : summary.runs) {
    const ClosedLoopMetrics& m = run.result.metrics;
    nlohmann::json c;
    c["name"] = run.name;
    c["tracking_error_max"] = number(m.tracking_error_max);
    c["tracking_error_relative_to_baseline"] = number(summary.relative_tracking_difference(run));
    c["time_per_input_mean_s"] = number(m.cycle_time_mean_s);
    c["time_per_input_max_s"] = number(m.cycle_time_max_s);
    c["time_per_input_p99_s"] = number(m.cycle_time_p99_s);
    c["iterations_mean"] = number(m.iterations_mean);
    c["iterations_std"] = number(m.iterations_std);
    c["qp_time_mean_s"] = number(m.qp_time_mean_s);
    c["simulation_time_mean_s"] = number(m.simulation_time_mean_s);
    c["offline_time_s"] = number(run.offline_time_s);
    c["steps"] = m.steps;
    c["controller_failures"] = m.controller_failures;
    c["rejected_inputs"] = m.rejected_inputs;
    c["not_converged_steps"] = m.not_converged_steps;
    c["completed"] = run.result.log.completed;
    for (const auto& [key, value] : run.extra) c[key] = number(value);
    doc["controllers"].push_back(std::move(c));
  }
  std::ofstream f(path);
  if (!f) throw std::runtime_error("write_summary_json: cannot open " + path);
  f << doc.dump(2) << '\n';
  if (!f) throw std::runtime_error("write_summary_json: failed writing " + path);
}

ProgressCallback progress_line(std::string name, Index steps) {
  const bool terminal = isatty(STDERR_FILENO) != 0;
  Index quarter_printed = 0;
  return [name = std::move(name), steps, terminal, quarter_printed](Index done,
                                                                    double mean_s) mutable {
    const bool last = done >= steps;
    const Index quarter = steps > 0 ? (4 * done) / steps : 4;
    if (!terminal && !last && quarter == quarter_printed) return;
    quarter_printed = quarter;
    std::fprintf(stderr, "%s  %-12s %5ld/%ld steps  %9.3f ms/step%s", terminal ? "\r" : "",
                 name.c_str(), static_cast<long>(done), static_cast<long>(steps), 1e3 * mean_s,
                 terminal && !last ? "" : "\n");
    std::fflush(stderr);
  };
}

void run_plot_script(const std::string& script, const std::string& out_dir) {
  const std::string command = "'" GPMPC_PLOT_PYTHON "' '" + script + "' '" + out_dir + "'";
  if (std::system(command.c_str()) == 0)
    std::cout << "plots: " << out_dir << "/*.png\n";
  else
    std::cerr << "plotting failed (needs python3-matplotlib): " << command << '\n';
}

}  // namespace gpmpc::examples

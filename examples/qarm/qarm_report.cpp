// The QArm example's report beside the common one: Table 1 against the paper's numbers and
// the CSV files of the plots (see qarm_report.hpp).
#include "qarm/qarm_report.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

namespace gpmpc::examples::qarm {

namespace {

// The paper's Table 1 (MATLAB, Intel i5-4590): error, offline s, solver s, simulation s,
// iterations, cycle s; NaN where the paper has "−".
struct PaperColumn {
  double error, offline, solver, simulation, iterations, cycle;
};
const std::map<std::string, PaperColumn>& paper_table() {
  const double na = std::numeric_limits<double>::quiet_NaN();
  static const std::map<std::string, PaperColumn> t = {
      {"LTI-Oracle", {0.0033, 3, na, na, na, 0.04}},
      {"LTI", {0.3229, 3, na, na, na, 0.04}},
      {"NL-Taylor", {0.0931, 245, 5.1, na, 1, 5.1}},
      {"LPV-EM", {0.0226, 3, 0.0142, 0.7760, 11, 8.6777}},
      {"LPV-EM-acc", {0.0226, 3, 0.0124, 0.7028, 6, 4.29}}};
  return t;
}

std::string cell(double ours, double paper) {
  std::ostringstream s;
  s << std::setprecision(3);
  if (std::isnan(ours))
    s << "-";
  else
    s << ours;
  s << " (";
  if (std::isnan(paper))
    s << "-";
  else
    s << paper;
  s << ")";
  return s.str();
}

}  // namespace

// Table 1: ours (paper's) per controller. Per-iteration times divide by the iterations.
void print_table1(std::ostream& os, const std::vector<QarmRun>& runs) {
  const double na = std::numeric_limits<double>::quiet_NaN();
  os << "\nTable 1, ours (paper's in brackets)\n" << std::left << std::setw(34) << "";
  for (const auto& r : runs) os << std::setw(22) << r.run.name;
  os << '\n';
  auto row = [&](const char* label, auto ours, auto paper) {
    os << std::setw(34) << label;
    for (const auto& r : runs) {
      const auto it = paper_table().find(r.run.name);
      os << std::setw(22) << cell(ours(r), it == paper_table().end() ? na : paper(it->second));
    }
    os << '\n';
  };
  auto is_lpv = [](const QarmRun& r) { return r.run.name.rfind("LPV", 0) == 0; };
  row(
      "1. tracking error (after k0)",
      [](const QarmRun& r) { return r.run.result.metrics.tracking_error_max; },
      [](const PaperColumn& p) { return p.error; });
  row(
      "2. offline model construction s", [](const QarmRun& r) { return r.run.offline_time_s; },
      [](const PaperColumn& p) { return p.offline; });
  row(
      "3. mean solver time / iteration s",
      [&](const QarmRun& r) {
        const auto& m = r.run.result.metrics;
        if (r.run.name == "NL-Taylor") return m.cycle_time_mean_s;
        return is_lpv(r) ? m.qp_time_mean_s / m.iterations_mean : na;
      },
      [](const PaperColumn& p) { return p.solver; });
  row(
      "4. mean simulation / iteration s",
      [&](const QarmRun& r) {
        const auto& m = r.run.result.metrics;
        return is_lpv(r) ? m.simulation_time_mean_s / m.iterations_mean : na;
      },
      [](const PaperColumn& p) { return p.simulation; });
  row(
      "5. mean iterations / cycle",
      [&](const QarmRun& r) {
        return r.run.name == "NL-Taylor" || is_lpv(r) ? r.run.result.metrics.iterations_mean : na;
      },
      [](const PaperColumn& p) { return p.iterations; });
  row(
      "6. mean control cycle s",
      [](const QarmRun& r) { return r.run.result.metrics.cycle_time_mean_s; },
      [](const PaperColumn& p) { return p.cycle; });
  row(
      "   max control cycle s",
      [](const QarmRun& r) { return r.run.result.metrics.cycle_time_max_s; },
      [](const PaperColumn&) { return std::numeric_limits<double>::quiet_NaN(); });
  os << "(NL-Taylor's iterations are Ipopt's; the paper counts one NLP per cycle. LPV iterations"
        " are QPs of Algorithm 1.)\n";
}

// End-effector path (forward kinematics of the measured joints) beside the reference path.
void write_end_effector_csv(const std::filesystem::path& path, const ClosedLoopLog& log) {
  std::ofstream f(path);
  f << "k,t,x,y,z,rx,ry,rz\n" << std::setprecision(10);
  for (Index k = 0; k < log.steps(); ++k) {
    const Eigen::Vector3d p = forward_kinematics(log.states.col(k).head<4>());
    const Eigen::Vector3d r = reference_end_effector(log.time[k]);
    f << k << ',' << log.time[k] << ',' << p.x() << ',' << p.y() << ',' << p.z() << ',' << r.x()
      << ',' << r.y() << ',' << r.z() << '\n';
  }
}

void write_scheduling_csv(const std::filesystem::path& path, const SchedulingTrace& trace) {
  std::ofstream f(path);
  f << "k,iteration,difference,accelerated\n" << std::setprecision(10);
  for (std::size_t k = 0; k < trace.difference.size(); ++k)
    for (std::size_t l = 0; l < trace.difference[k].size(); ++l)
      f << k << ',' << l + 1 << ',' << trace.difference[k][l] << ','
        << (l < trace.accelerated[k].size() && trace.accelerated[k][l] ? 1 : 0) << '\n';
}

void write_prediction_csv(const std::filesystem::path& path, const Prediction& p) {
  std::ofstream f(path);
  f << "i";
  for (int j = 1; j <= 8; ++j) f << ",x" << j << ",x" << j << "_std";
  for (int j = 1; j <= 4; ++j) f << ",u" << j << ",u" << j << "_std";
  f << '\n' << std::setprecision(10);
  const Index np = p.input_mean.cols();
  for (Index i = 0; i <= np; ++i) {
    f << i;
    for (Index j = 0; j < 8; ++j) f << ',' << p.state_mean(j, i) << ',' << p.state_std(j, i);
    for (Index j = 0; j < 4; ++j) {
      const Index c = std::min(i, np - 1);  // the input holds its last value at i = Np
      f << ',' << p.input_mean(j, c) << ',' << p.input_std(j, c);
    }
    f << '\n';
  }
}

void write_training_csv(const std::filesystem::path& path, const TrainingData& d) {
  std::ofstream f(path);
  f << "k,q1,q2,q3,q4,x,y,z\n" << std::setprecision(8);
  for (Index k = 0; k < d.inputs.cols(); ++k) {
    const Eigen::Vector3d p = forward_kinematics(d.states.col(k).head<4>());
    f << k;
    for (Index j = 0; j < 4; ++j) f << ',' << d.states(j, k);
    f << ',' << p.x() << ',' << p.y() << ',' << p.z() << '\n';
  }
}

}  // namespace gpmpc::examples::qarm

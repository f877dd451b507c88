// The dictionary's stop rules compared on a family of logs (the table of docs/fitting.md):
// per log, the held-out RMSE against the true function of the GP on every point, and per rule
// the dictionary size and its held-out RMSE as a multiple of the every-point GP's. The
// hyperparameters are trained once per log (on at most 1000 points) and shared by the rules,
// which run without the time budget, so that the table does not depend on the machine.
//
//   build/release/benchmarks/dictionary_rules           the whole family
//   build/release/benchmarks/dictionary_rules --quick   the first three logs
#include <Eigen/Cholesky>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "gpmpc/gp/dictionary.hpp"
#include "gpmpc/gp/gp_output.hpp"
#include "gpmpc/gp/training.hpp"
#include "support/fit_family.hpp"

namespace {

using gpmpc::DictionarySettings;
using gpmpc::Index;
using gpmpc::RowMatrixX;
using gpmpc::SeArdHyperparameters;
using gpmpc::VectorXd;
using gpmpc::test::FamilySpec;
using gpmpc::test::FamilyTarget;

constexpr double kInfinity = std::numeric_limits<double>::infinity();

struct Rule {
  const char* name;
  std::function<DictionarySettings(const SeArdHyperparameters&)> settings;
};

DictionarySettings untimed() {
  DictionarySettings s;
  s.time_budget = kInfinity;
  return s;
}

std::vector<Rule> rules() {
  auto variance_rule = [](double threshold) {
    return [threshold](const SeArdHyperparameters&) {
      DictionarySettings s = untimed();
      s.accuracy_tolerance = kInfinity;
      s.variance_threshold = threshold;
      return s;
    };
  };
  auto noise_rule = [](double multiple) {
    return [multiple](const SeArdHyperparameters& h) {
      DictionarySettings s = untimed();
      s.accuracy_tolerance = kInfinity;
      s.variance_threshold = multiple * h.noise_variance() / h.signal_variance();
      return s;
    };
  };
  auto accuracy_rule = [](double tolerance) {
    return [tolerance](const SeArdHyperparameters&) {
      DictionarySettings s = untimed();
      s.accuracy_tolerance = tolerance;
      return s;
    };
  };
  return {{"σ² ≤ 0.01σg²", variance_rule(1e-2)}, {"σ² ≤ σv²", noise_rule(1.0)},
          {"σ² ≤ 0.1σv²", noise_rule(0.1)},      {"gap ≤ 1", accuracy_rule(1.0)},
          {"gap ≤ 0.5", accuracy_rule(0.5)},     {"gap ≤ 0.25 (default)", accuracy_rule(0.25)},
          {"gap ≤ 0.1", accuracy_rule(0.1)}};
}

std::vector<FamilySpec> family() {
  using T = FamilyTarget;
  // The three logs of the measurement (absolute noise), then relative noise.
  return {{T::duffing, 2, 200, 0, 0.05, 1},  {T::smooth, 3, 600, 0, 0.02, 2},
          {T::trend, 1, 400, 0, 0.01, 3},    {T::smooth, 1, 100, 1e-3, 0, 4},
          {T::smooth, 1, 1000, 0.1, 0, 5},   {T::smooth, 2, 400, 1.0, 0, 6},
          {T::smooth, 3, 2000, 0.01, 0, 7},  {T::smooth, 6, 1000, 0.01, 0, 8},
          {T::smooth, 6, 5000, 0.1, 0, 9},   {T::trend, 1, 5000, 0.01, 0, 10},
          {T::trend, 2, 1000, 0.1, 0, 11},   {T::trend, 4, 400, 1e-3, 0, 12},
          {T::rough, 1, 400, 0.01, 0, 13},   {T::rough, 1, 2000, 1.0, 0, 14},
          {T::rough, 2, 1000, 0.1, 0, 15},   {T::rough, 3, 2000, 1e-3, 0, 16},
          {T::duffing, 2, 1000, 0.1, 0, 17}, {T::duffing, 2, 5000, 1.0, 0, 18}};
}

double rmse(const VectorXd& prediction, const VectorXd& truth) {
  return std::sqrt((prediction - truth).squaredNorm() / double(truth.size()));
}

// The GP on every point: its mean at the held-out inputs (no K⁻¹, unlike GpOutput).
VectorXd every_point_mean(const SeArdHyperparameters& h, const RowMatrixX<double>& x,
                          const VectorXd& y, const RowMatrixX<double>& at) {
  const Index n = x.rows();
  Eigen::MatrixXd gram(n, n);
  for (Index j = 0; j < n; ++j)
    for (Index i = j; i < n; ++i) gram(i, j) = gpmpc::se_ard_kernel(h, x.row(i), x.row(j));
  gram.diagonal().array() += h.noise_variance();
  const VectorXd alpha = Eigen::LLT<Eigen::MatrixXd>(gram).solve(y);
  VectorXd mean(at.rows());
  for (Index p = 0; p < at.rows(); ++p) {
    double m = 0;
    for (Index i = 0; i < n; ++i) m += alpha[i] * gpmpc::se_ard_kernel(h, at.row(p), x.row(i));
    mean[p] = m;
  }
  return mean;
}

VectorXd dictionary_mean(const SeArdHyperparameters& h, const RowMatrixX<double>& x,
                         const VectorXd& y, const std::vector<Index>& points,
                         const RowMatrixX<double>& at) {
  RowMatrixX<double> inputs(Index(points.size()), x.cols());
  VectorXd targets(inputs.rows());
  for (std::size_t k = 0; k < points.size(); ++k) {
    inputs.row(Index(k)) = x.row(points[k]);
    targets[Index(k)] = y[points[k]];
  }
  const gpmpc::GpOutput gp(h, std::move(inputs), std::move(targets));
  VectorXd mean(at.rows());
  for (Index p = 0; p < at.rows(); ++p) mean[p] = gp.mean(at.row(p).transpose());
  return mean;
}

void print_header(const std::vector<Rule>& rs) {
  std::printf("| log | every point: RMSE |");
  for (const Rule& r : rs) std::printf(" %s |", r.name);
  std::printf(" default: gap / std, stop |\n|---|---|");
  for (std::size_t k = 0; k <= rs.size(); ++k) std::printf("---|");
  std::printf("\n");
}

void print_log(const FamilySpec& spec, const std::vector<Rule>& rs) {
  const gpmpc::test::FamilyLog log = gpmpc::test::make_family_log(spec);
  gpmpc::TrainingSettings training;
  training.max_points = 1000;
  const SeArdHyperparameters h =
      gpmpc::train_hyperparameters(log.inputs, log.targets, training).hyperparameters;
  const gpmpc::MergedData merged = gpmpc::merge_duplicate_inputs(log.inputs, log.targets);
  const double every =
      rmse(every_point_mean(h, merged.inputs, merged.targets, log.test_inputs), log.test_truth);
  std::printf("| %s | %.3g |", gpmpc::test::family_name(spec, log).c_str(), every);
  for (const Rule& r : rs) {
    const gpmpc::DictionarySelection s =
        gpmpc::select_dictionary(merged.inputs, merged.targets, h, r.settings(h));
    const double ratio =
        rmse(dictionary_mean(h, merged.inputs, merged.targets, s.points, log.test_inputs),
             log.test_truth) /
        every;
    const bool capped = s.stop == gpmpc::DictionaryStop::max_size;
    std::printf(" %zu%s, %s%.2f%s |", s.points.size(), capped ? " (cap)" : "",
                ratio > 1.25 ? "**" : "", ratio, ratio > 1.25 ? "**" : "");
  }
  const gpmpc::DictionarySelection d =
      gpmpc::select_dictionary(merged.inputs, merged.targets, h, untimed());
  std::printf(" %.2f, %s |\n", d.gap_rms / d.reference_std, gpmpc::to_string(d.stop));
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  const bool quick = argc > 1 && std::string(argv[1]) == "--quick";
  std::vector<FamilySpec> logs = family();
  if (quick) logs.resize(3);
  const std::vector<Rule> rs = rules();
  std::printf(
      "Per rule: dictionary size (cap: stopped at max_size = 2000), held-out RMSE / every "
      "point's (bold: above 1.25).\n\n");
  print_header(rs);
  for (const FamilySpec& spec : logs) print_log(spec, rs);
  return 0;
}

// Logs of known functions, for the dictionary rules' table (benchmarks/dictionary_rules.cpp)
// and the fit tests: inputs uniform in [−2, 2]^D, targets the function plus Gaussian noise,
// and a held-out set of noise-free values of the function at fresh inputs.
#pragma once

#include <Eigen/Dense>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <random>
#include <string>

#include "gpmpc/fwd.hpp"

namespace gpmpc::test {

/// The functions of the family.
enum class FamilyTarget {
  duffing,  ///< −2p³ − 0.4v|v| (D = 2): a polynomial and a kink in the derivative.
  smooth,   ///< Σₖ sin((k + 1)xₖ/2 + k)/(k + 1) + x₀x₁/2: smooth, unequal relevance.
  trend,    ///< 1.5 Σₖ xₖ + sin(3x₀): a linear trend with a faster wave on it.
  rough,  ///< |x₀| + 0.3 sin(5x₀) + Σₖ₌₁ |xₖ − 0.3|/2: kinks the SE kernel cannot fit exactly.
};

inline const char* to_string(FamilyTarget t) {
  switch (t) {
    case FamilyTarget::duffing:
      return "duffing";
    case FamilyTarget::smooth:
      return "smooth";
    case FamilyTarget::trend:
      return "trend";
    case FamilyTarget::rough:
      return "rough";
  }
  return "?";
}

/// One log of the family: which function, its input dimension, rows and noise.
struct FamilySpec {
  FamilyTarget target = FamilyTarget::smooth;
  Index inputs = 1;
  Index rows = 100;
  /// Noise std as a fraction of the function's spread over the rows; used if noise_std is 0.
  double noise_ratio = 0;
  double noise_std = 0;  ///< Absolute noise std (0: noise_ratio instead).
  std::uint64_t seed = 1;
};

struct FamilyLog {
  RowMatrixX<double> inputs;       ///< rows × D.
  VectorXd targets;                ///< The function plus noise.
  double noise_std = 0;            ///< The noise's std.
  double spread = 0;               ///< The function's spread over the rows.
  RowMatrixX<double> test_inputs;  ///< Held-out inputs.
  VectorXd test_truth;             ///< The function at them, without noise.
};

inline double family_function(FamilyTarget t, const Eigen::Ref<const VectorXd>& x) {
  const Index d = x.size();
  double f = 0;
  switch (t) {
    case FamilyTarget::duffing:
      return -2 * x[0] * x[0] * x[0] - 0.4 * x[1] * std::abs(x[1]);
    case FamilyTarget::smooth:
      for (Index k = 0; k < d; ++k)
        f += std::sin(double(k + 1) * x[k] / 2 + double(k)) / double(k + 1);
      return d > 1 ? f + x[0] * x[1] / 2 : f;
    case FamilyTarget::trend:
      return 1.5 * x.sum() + std::sin(3 * x[0]);
    case FamilyTarget::rough:
      f = std::abs(x[0]) + 0.3 * std::sin(5 * x[0]);
      for (Index k = 1; k < d; ++k) f += std::abs(x[k] - 0.3) / 2;
      return f;
  }
  return f;
}

inline RowMatrixX<double> family_inputs(Index rows, Index d, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> uniform(-2, 2);
  RowMatrixX<double> x(rows, d);
  for (Index i = 0; i < rows; ++i)
    for (Index k = 0; k < d; ++k) x(i, k) = uniform(rng);
  return x;
}

inline VectorXd family_values(FamilyTarget t, const RowMatrixX<double>& x) {
  VectorXd f(x.rows());
  for (Index i = 0; i < x.rows(); ++i) f[i] = family_function(t, x.row(i).transpose());
  return f;
}

inline FamilyLog make_family_log(const FamilySpec& spec, Index test_rows = 2000) {
  std::mt19937_64 rng(spec.seed);
  FamilyLog log;
  log.inputs = family_inputs(spec.rows, spec.inputs, rng);
  const VectorXd truth = family_values(spec.target, log.inputs);
  log.spread = std::sqrt((truth.array() - truth.mean()).square().sum() / double(truth.size() - 1));
  log.noise_std = spec.noise_std > 0 ? spec.noise_std : spec.noise_ratio * log.spread;
  std::normal_distribution<double> normal(0, log.noise_std);
  log.targets = truth;
  for (Index i = 0; i < log.targets.size(); ++i) log.targets[i] += normal(rng);
  log.test_inputs = family_inputs(test_rows, spec.inputs, rng);
  log.test_truth = family_values(spec.target, log.test_inputs);
  return log;
}

/// A short name: "smooth D=3 N=600 noise 0.02".
inline std::string family_name(const FamilySpec& spec, const FamilyLog& log) {
  char buffer[96];
  std::snprintf(buffer, sizeof buffer, "%s D=%ld N=%ld noise %.3g", to_string(spec.target),
                long(spec.inputs), long(spec.rows), log.noise_std);
  return buffer;
}

}  // namespace gpmpc::test

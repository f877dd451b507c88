/// \file
/// Test support shared by the tests and the benchmarks (header-only, no GoogleTest needed to
/// include it): random GP models and input covariances with fixed seeds, and an
/// EXPECT_EIGEN_NEAR-style matrix comparison.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "gpmpc/gp/gp_model.hpp"

namespace gpmpc::test {

/// Ranges a random GP output is drawn from (all uniform).
struct RandomGpSettings {
  double input_half_width = 1.5;  ///< dictionary inputs uniform in [−a, a]^D.
  double lengthscale_min = 0.6;   ///< ℓ_d ∈ [min, max] · sqrt(D) (√D keeps kernel values of
  double lengthscale_max = 1.6;   ///< random pairs of points O(1) in any dimension).
  double signal_std_min = 0.5;    ///< σg range.
  double signal_std_max = 1.5;
  double noise_std_min = 0.05;  ///< σv range (> 0 keeps K well conditioned).
  double noise_std_max = 0.3;
};

/// Uniform vector in [−half_width, half_width]^n.
inline VectorXd random_vector(std::mt19937_64& rng, Index n, double half_width) {
  std::uniform_real_distribution<double> u(-half_width, half_width);
  VectorXd v(n);
  for (Index k = 0; k < n; ++k) v[k] = u(rng);
  return v;
}

/// Matrix of independent standard normal entries.
inline MatrixXd random_normal_matrix(std::mt19937_64& rng, Index rows, Index cols) {
  std::normal_distribution<double> n01(0.0, 1.0);
  MatrixXd m(rows, cols);
  for (Index c = 0; c < cols; ++c)
    for (Index r = 0; r < rows; ++r) m(r, c) = n01(rng);
  return m;
}

/// One GP output with N random dictionary points in D dimensions and targets from a smooth
/// random function (a sum of a few random sinusoids) plus noise of the drawn σv.
inline GpOutput random_gp_output(std::mt19937_64& rng, Index dim, Index n,
                                 const RandomGpSettings& opt = {}) {
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  auto uniform = [&](double lo, double hi) { return lo + (hi - lo) * u01(rng); };
  SeArdHyperparameters hyper;
  hyper.signal_std = uniform(opt.signal_std_min, opt.signal_std_max);
  hyper.noise_std = uniform(opt.noise_std_min, opt.noise_std_max);
  hyper.lengthscales.resize(dim);
  const double scale = std::sqrt(static_cast<double>(dim));
  for (Index d = 0; d < dim; ++d)
    hyper.lengthscales[d] = scale * uniform(opt.lengthscale_min, opt.lengthscale_max);

  RowMatrixX<double> inputs(n, dim);
  for (Index t = 0; t < n; ++t)
    inputs.row(t) = random_vector(rng, dim, opt.input_half_width).transpose();
  const MatrixXd freq = random_normal_matrix(rng, 3, dim);
  const VectorXd phase = random_vector(rng, 3, 3.0);
  std::normal_distribution<double> n01(0.0, 1.0);
  VectorXd targets(n);
  for (Index t = 0; t < n; ++t) {
    double f = 0;
    for (Index k = 0; k < 3; ++k)
      f += std::sin(freq.row(k).dot(inputs.row(t).transpose()) / hyper.lengthscales.mean() * 1.5 +
                    phase[k]);
    targets[t] = hyper.signal_std * f / std::sqrt(3.0) + hyper.noise_std * n01(rng);
  }
  return GpOutput(hyper, inputs, targets);
}

/// A model with one output per entry of `sizes` (dictionary sizes may differ, and be 0).
inline GpModel random_gp_model(std::mt19937_64& rng, Index dim, const std::vector<Index>& sizes,
                               const RandomGpSettings& opt = {}) {
  std::vector<GpOutput> outs;
  for (Index n : sizes) outs.push_back(random_gp_output(rng, dim, n, opt));
  return GpModel(std::move(outs));
}

/// The same model with every dictionary input and every lengthscale multiplied by `s`:
/// g_s(w) = g(w / s) exactly (K, β and K⁻¹ are unchanged up to rounding).
inline GpModel scaled_gp_model(const GpModel& model, double s) {
  std::vector<GpOutput> outs;
  for (const auto& o : model.outputs()) {
    SeArdHyperparameters h = o.hyperparameters();
    h.lengthscales *= s;
    outs.emplace_back(h, RowMatrixX<double>(o.inputs() * s), o.targets(), o.scaling());
  }
  return GpModel(std::move(outs));
}

/// The same model with output i given the prior mean and output scale `scalings[i]`
/// (z_i = m_i + s_i·g_i, OutputScaling): every g_i (hyperparameters, dictionary, targets) is
/// unchanged.
inline GpModel with_scalings(const GpModel& model, const std::vector<OutputScaling>& scalings) {
  std::vector<GpOutput> outs;
  for (Index i = 0; i < model.output_dim(); ++i) {
    const GpOutput& o = model.output(i);
    outs.emplace_back(o.hyperparameters(), o.inputs(), o.targets(),
                      scalings[static_cast<std::size_t>(i)]);
  }
  return GpModel(std::move(outs));
}

/// Random PSD covariance A Aᵀ of the given rank (0 ≤ rank ≤ n; rank < n is singular),
/// scaled so that its trace is n · scale².
inline MatrixXd random_covariance(std::mt19937_64& rng, Index n, Index rank, double scale) {
  if (rank == 0) return MatrixXd::Zero(n, n);
  const MatrixXd a = random_normal_matrix(rng, n, rank);
  MatrixXd s = a * a.transpose();
  s *= static_cast<double>(n) * scale * scale / s.trace();
  return 0.5 * (s + s.transpose());
}

/// Σw = [Σx, −ΣxKᵀ; −KΣx, KΣxKᵀ] of the feedback input policy u = μu − K(x − μx), eq. (18):
/// rank nx at most, so singular whenever nu > 0 (the common case in the MPC).
inline MatrixXd random_feedback_covariance(std::mt19937_64& rng, Index nx, Index nu, double scale) {
  const MatrixXd sx = random_covariance(rng, nx, nx, scale);
  const MatrixXd k = random_normal_matrix(rng, nu, nx) * 0.5;
  MatrixXd s(nx + nu, nx + nu);
  s.topLeftCorner(nx, nx) = sx;
  s.topRightCorner(nx, nu) = -sx * k.transpose();
  s.bottomLeftCorner(nu, nx) = -k * sx;
  s.bottomRightCorner(nu, nu) = k * sx * k.transpose();
  return 0.5 * (s + s.transpose());
}

/// Empty if a and b have equal sizes and |a − b| ≤ tol entrywise; otherwise a description of
/// the mismatch (sizes, or the worst entry and both matrices). Works for vectors too.
template <typename A, typename B>
std::string eigen_mismatch(const Eigen::MatrixBase<A>& a_expr, const Eigen::MatrixBase<B>& b_expr,
                           double tol) {
  const typename A::PlainObject a = a_expr;  // products and other expressions, evaluated once
  const typename B::PlainObject b = b_expr;
  std::ostringstream os;
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    os << "sizes differ: " << a.rows() << "x" << a.cols() << " vs " << b.rows() << "x" << b.cols();
    return os.str();
  }
  double worst = -1;
  Index wr = 0, wc = 0;
  bool bad = false;
  for (Index c = 0; c < a.cols(); ++c)
    for (Index r = 0; r < a.rows(); ++r) {
      const double x = static_cast<double>(a(r, c)), y = static_cast<double>(b(r, c));
      const double e = std::abs(x - y);
      if (!(e <= tol)) bad = true;  // NaN counts as a mismatch
      if (!(e <= worst)) {
        worst = e;
        wr = r;
        wc = c;
      }
    }
  if (!bad) return {};
  os.precision(17);
  os << "entry (" << wr << "," << wc << ") differs by " << worst << " > tol " << tol << ": "
     << a(wr, wc) << " vs " << b(wr, wc) << "\nfirst:\n"
     << a << "\nsecond:\n"
     << b;
  return os.str();
}

}  // namespace gpmpc::test

/// EXPECT that two Eigen matrices/vectors have equal sizes and agree entrywise within `tol`
/// (absolute). Needs <gtest/gtest.h> where it is used.
#define EXPECT_EIGEN_NEAR(a, b, tol)                                              \
  do {                                                                            \
    const std::string gpmpc_mismatch_ = ::gpmpc::test::eigen_mismatch(a, b, tol); \
    EXPECT_TRUE(gpmpc_mismatch_.empty()) << #a " vs " #b ": " << gpmpc_mismatch_; \
  } while (0)

/// ASSERT version of EXPECT_EIGEN_NEAR.
#define ASSERT_EIGEN_NEAR(a, b, tol)                                              \
  do {                                                                            \
    const std::string gpmpc_mismatch_ = ::gpmpc::test::eigen_mismatch(a, b, tol); \
    ASSERT_TRUE(gpmpc_mismatch_.empty()) << #a " vs " #b ": " << gpmpc_mismatch_; \
  } while (0)

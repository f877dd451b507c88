/// \file
/// Polytopic constraints and their chance-constraint tightening, eq. (16) → (21).
#pragma once

#include <algorithm>
#include <boost/math/distributions/normal.hpp>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// Φ⁻¹(p), the standard normal quantile, for 0 < p < 1 (Boost.Math: accurate to a few ulps).
/// \throws std::invalid_argument outside (0, 1).
inline double normal_quantile(double p) {
  if (!(p > 0 && p < 1))
    throw std::invalid_argument("normal_quantile: p must lie in (0, 1), got " + std::to_string(p));
  return boost::math::quantile(boost::math::normal_distribution<double>(), p);
}

/// sᵀ Σ s for a row vector s, clamped at 0 against rounding. Written out so that nothing is
/// allocated; zero entries of s (most of a polytope row's) are skipped.
template <typename Row, typename Cov>
double quadratic_form(const Row& s, const Cov& cov) {
  double v = 0;
  for (Index b = 0; b < s.size(); ++b) {
    if (s[b] == 0) continue;
    double column = 0;
    for (Index a = 0; a < s.size(); ++a) column += s[a] * cov(a, b);
    v += column * s[b];
  }
  return std::max(0.0, v);
}

/// The polytope { v : Sᵀ_j v ≤ s_j, j = 1..n } stored as rows: normals (n × dim), bounds (n).
/// Rows with s_j = +∞ are allowed (no constraint).
struct Polytope {
  MatrixXd normals;  ///< Row j is S_jᵀ.
  VectorXd bounds;   ///< s_j.

  Index rows() const { return normals.rows(); }
  Index dim() const { return normals.cols(); }

  /// The box lower ≤ v ≤ upper as 2·dim rows (±e_k); infinite sides become +∞ bounds.
  /// \throws std::invalid_argument if sizes differ, an entry is NaN or lower_k > upper_k.
  static Polytope box(const Eigen::Ref<const VectorXd>& lower,
                      const Eigen::Ref<const VectorXd>& upper) {
    if (lower.size() != upper.size())
      throw std::invalid_argument("box: lower has " + std::to_string(lower.size()) +
                                  " entries, upper " + std::to_string(upper.size()));
    const Index n = lower.size();
    Polytope p{MatrixXd::Zero(2 * n, n), VectorXd(2 * n)};
    for (Index k = 0; k < n; ++k) {
      if (std::isnan(lower[k]) || std::isnan(upper[k]))
        throw std::invalid_argument("box: bound " + std::to_string(k) + " is NaN");
      if (lower[k] > upper[k])
        throw std::invalid_argument(
            "box: lower[" + std::to_string(k) + "] = " + std::to_string(lower[k]) + " > upper[" +
            std::to_string(k) + "] = " + std::to_string(upper[k]) + " (infeasible)");
      p.normals(2 * k, k) = 1;
      p.bounds[2 * k] = upper[k];
      p.normals(2 * k + 1, k) = -1;
      p.bounds[2 * k + 1] = -lower[k];
    }
    return p;
  }

  /// The one coordinate row j bounds (its single nonzero column), or −1 if it bounds several.
  Index axis_of_row(Index j) const {
    Index axis = -1;
    for (Index c = 0; c < dim(); ++c)
      if (normals(j, c) != 0) {
        if (axis >= 0) return -1;
        axis = c;
      }
    return axis;
  }

  /// The box implied by the axis-aligned rows alone (a superset of the polytope): lower ≤ v ≤
  /// upper, ±∞ where no such row bounds that side. `lower` and `upper` are resized to dim().
  void implied_box(VectorXd& lower, VectorXd& upper) const {
    lower.setConstant(dim(), -std::numeric_limits<double>::infinity());
    upper.setConstant(dim(), std::numeric_limits<double>::infinity());
    for (Index j = 0; j < rows(); ++j) {
      const Index k = axis_of_row(j);
      if (k < 0) continue;
      const double bound = bounds[j] / normals(j, k);
      if (normals(j, k) > 0)
        upper[k] = std::min(upper[k], bound);
      else
        lower[k] = std::max(lower[k], bound);
    }
  }

  /// \throws std::invalid_argument naming `what` if the polytope is malformed for `dim`.
  void validate(Index expected_dim, const std::string& what) const {
    if (rows() > 0 && dim() != expected_dim)
      throw std::invalid_argument(what + ": normals have " + std::to_string(dim()) +
                                  " columns, expected " + std::to_string(expected_dim));
    if (bounds.size() != rows())
      throw std::invalid_argument(what + ": " + std::to_string(rows()) + " normals but " +
                                  std::to_string(bounds.size()) + " bounds");
    if (!normals.allFinite()) throw std::invalid_argument(what + ": normals not finite");
    for (Index j = 0; j < rows(); ++j)
      if (std::isnan(bounds[j]) || bounds[j] == -std::numeric_limits<double>::infinity())
        throw std::invalid_argument(what + ": bound " + std::to_string(j) +
                                    " is NaN or -inf (infeasible)");
  }
};

/// Chance constraint P(Sᵀ_j v ≤ s_j for all j) ≥ p for Gaussian v ~ N(μ, Σ), made
/// deterministic by Boole's inequality (each row gets (1 − p)/n) and the Gaussian quantile:
/// Sᵀ_j μ ≤ s_j − Φ⁻¹(1 − (1 − p)/n) · sqrt(Sᵀ_j Σ S_j), eq. (21).
class ChanceConstraint {
 public:
  ChanceConstraint() = default;
  /// \param probability p ∈ (0, 1); p = 1 is not allowed (infinite tightening).
  ChanceConstraint(Polytope polytope, double probability, Index dim, const std::string& what)
      : polytope_(std::move(polytope)), probability_(probability) {
    polytope_.validate(dim, what);
    if (!(probability > 0 && probability < 1))
      throw std::invalid_argument(what + ": probability must lie in (0, 1), got " +
                                  std::to_string(probability));
    factor_ = polytope_.rows() > 0
                  ? normal_quantile(1 - (1 - probability) / double(polytope_.rows()))
                  : 0.0;
  }

  const Polytope& polytope() const { return polytope_; }
  double probability() const { return probability_; }
  Index rows() const { return polytope_.rows(); }
  /// Φ⁻¹(1 − (1 − p)/n).
  double factor() const { return factor_; }

  /// The tightened bound of row j, s_j − factor · sqrt(Sᵀ_j Σ S_j). No allocation.
  template <typename Cov>
  double tightened_bound(Index j, const Cov& cov) const {
    return polytope_.bounds[j] - factor_ * std::sqrt(quadratic_form(polytope_.normals.row(j), cov));
  }

  /// Every tightened bound into `out` (size n). No allocation.
  template <typename Derived>
  void tightened_bounds(const Eigen::MatrixBase<Derived>& cov, Eigen::Ref<VectorXd> out) const {
    for (Index j = 0; j < rows(); ++j) out[j] = tightened_bound(j, cov);
  }

 private:
  Polytope polytope_;
  double probability_ = 0.5;
  double factor_ = 0;
};

}  // namespace gpmpc

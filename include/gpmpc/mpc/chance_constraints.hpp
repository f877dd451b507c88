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

  Index rows() const { return normals.rows(); }  ///< Number of rows.
  Index dim() const { return normals.cols(); }   ///< Dimension of the constrained vector.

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

/// Exact-penalty weights of soft constraint rows: row j may be violated by a slack σ_j ≥ 0 at
/// the cost ρ1_j σ_j + ½ ρ2_j σ_j² (ρ1 = `linear`, ρ2 = `quadratic`, one entry per row). The
/// penalty is exact — the soft problem has the hard problem's solution whenever that exists —
/// once ρ1_j exceeds the multiplier of row j in the hard problem; ρ2 does not affect exactness
/// (its derivative vanishes at σ = 0) and must be positive, because the bundled dual active-set
/// solvers need a positive definite Hessian in the slacks (docs/qp.md).
struct SoftPenalty {
  VectorXd linear;     ///< ρ1, per row, ≥ 0.
  VectorXd quadratic;  ///< ρ2, per row, > 0.

  /// The same weights for all `rows` rows.
  static SoftPenalty uniform(Index rows, double linear, double quadratic) {
    return {VectorXd::Constant(rows, linear), VectorXd::Constant(rows, quadratic)};
  }
  /// \throws std::invalid_argument naming `what` on a size other than `rows`, a weight that is
  ///         not finite, ρ1 < 0 or ρ2 ≤ 0.
  void validate(Index rows, const std::string& what) const {
    if (linear.size() != rows || quadratic.size() != rows)
      throw std::invalid_argument(what + ": soft penalty needs " + std::to_string(rows) +
                                  " weights, got " + std::to_string(linear.size()) +
                                  " linear and " + std::to_string(quadratic.size()) + " quadratic");
    for (Index j = 0; j < rows; ++j) {
      if (!std::isfinite(linear[j]) || linear[j] < 0)
        throw std::invalid_argument(what + ": linear soft weight " + std::to_string(j) +
                                    " must be finite and >= 0");
      if (!std::isfinite(quadratic[j]) || !(quadratic[j] > 0))
        throw std::invalid_argument(what + ": quadratic soft weight " + std::to_string(j) +
                                    " must be finite and > 0 (the QP solvers need a positive "
                                    "definite Hessian in the slacks)");
    }
  }
};

/// Chance constraint P(Sᵀ_j v ≤ s_j for all j) ≥ p for Gaussian v ~ N(μ, Σ), made
/// deterministic by Boole's inequality (each row gets (1 − p)/n) and the Gaussian quantile:
/// Sᵀ_j μ ≤ s_j − Φ⁻¹(1 − (1 − p)/n) · sqrt(Sᵀ_j Σ S_j), eq. (21).
///
/// Capped back-off: a row j that bounds one coordinate and has an opposite row on the same
/// coordinate (a box side) never backs off by more than max_backoff_fraction times the box's
/// half-width, so the tightened box keeps at least (1 − max_backoff_fraction) of its width and
/// cannot become empty however large Σ grows. Where the cap binds, the row holds with a
/// probability below its share of p: tightened_bound() reports it.
class ChanceConstraint {
 public:
  /// Default of max_backoff_fraction: the tightened box keeps at least 10 % of its width.
  static constexpr double kDefaultMaxBackoffFraction = 0.9;

  ChanceConstraint() = default;
  /// \param polytope the rows S_jᵀ v ≤ s_j, validated on `dim` columns.
  /// \param probability p ∈ (0, 1); p = 1 is not allowed (infinite tightening).
  /// \param dim the dimension of the constrained vector (nx or nu).
  /// \param what the name that error messages give the constraint.
  /// \param max_backoff_fraction in (0, 1): the cap of the box rows' back-off, as a fraction of
  ///        the half-width.
  ChanceConstraint(Polytope polytope, double probability, Index dim, const std::string& what,
                   double max_backoff_fraction = kDefaultMaxBackoffFraction)
      : polytope_(std::move(polytope)), probability_(probability) {
    polytope_.validate(dim, what);
    if (!(probability > 0 && probability < 1))
      throw std::invalid_argument(what + ": probability must lie in (0, 1), got " +
                                  std::to_string(probability));
    if (!(max_backoff_fraction > 0 && max_backoff_fraction < 1))
      throw std::invalid_argument(what + ": max_backoff_fraction must lie in (0, 1), got " +
                                  std::to_string(max_backoff_fraction));
    factor_ = polytope_.rows() > 0
                  ? normal_quantile(1 - (1 - probability) / double(polytope_.rows()))
                  : 0.0;
    compute_backoff_caps(max_backoff_fraction);
  }

  const Polytope& polytope() const { return polytope_; }  ///< The untightened rows.
  double probability() const { return probability_; }     ///< p
  Index rows() const { return polytope_.rows(); }         ///< Number of rows n.
  /// Φ⁻¹(1 − (1 − p)/n).
  double factor() const { return factor_; }
  /// The largest back-off of row j (+∞ for a row that is not a side of a finite box).
  double backoff_cap(Index j) const { return backoff_cap_[j]; }

  /// The tightened bound of row j, s_j − min(factor · sqrt(Sᵀ_j Σ S_j), backoff_cap(j)); sets
  /// *capped (if given) to whether the cap bound. No allocation.
  template <typename Cov>
  double tightened_bound(Index j, const Cov& cov, bool* capped = nullptr) const {
    const double backoff = factor_ * std::sqrt(quadratic_form(polytope_.normals.row(j), cov));
    const bool cap = backoff > backoff_cap_[j];
    if (capped) *capped = cap;
    return polytope_.bounds[j] - (cap ? backoff_cap_[j] : backoff);
  }

  /// Every tightened bound into `out` (size n). No allocation.
  /// \returns whether the cap bound in some row.
  template <typename Derived>
  bool tightened_bounds(const Eigen::MatrixBase<Derived>& cov, Eigen::Ref<VectorXd> out) const {
    bool any = false;
    for (Index j = 0; j < rows(); ++j) {
      bool capped = false;
      out[j] = tightened_bound(j, cov, &capped);
      any = any || capped;
    }
    return any;
  }

 private:
  // Row j and row o bound the same coordinate k from opposite sides: the box's half-width on
  // k is (upper − lower)/2, the same for both rows.
  void compute_backoff_caps(double fraction) {
    backoff_cap_.setConstant(rows(), std::numeric_limits<double>::infinity());
    for (Index j = 0; j < rows(); ++j) {
      const Index k = polytope_.axis_of_row(j);
      if (k < 0 || !std::isfinite(polytope_.bounds[j])) continue;
      const double a = polytope_.normals(j, k);
      for (Index o = 0; o < rows(); ++o) {
        if (o == j || polytope_.axis_of_row(o) != k || !std::isfinite(polytope_.bounds[o]))
          continue;
        const double b = polytope_.normals(o, k);
        if ((a > 0) == (b > 0)) continue;
        const double upper = a > 0 ? polytope_.bounds[j] / a : polytope_.bounds[o] / b;
        const double lower = a > 0 ? polytope_.bounds[o] / b : polytope_.bounds[j] / a;
        const double half_width = std::max(0.0, 0.5 * (upper - lower));
        // The cap is a back-off in the units of row j (its normal's scale |a|).
        backoff_cap_[j] = std::min(backoff_cap_[j], fraction * half_width * std::abs(a));
      }
    }
  }

  Polytope polytope_;
  double probability_ = 0.5;
  double factor_ = 0;
  VectorXd backoff_cap_;
};

}  // namespace gpmpc

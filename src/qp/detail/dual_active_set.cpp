// The dual active-set iteration (qp/detail/dual_active_set.hpp): what does not depend on the
// backend.
#include "gpmpc/qp/detail/dual_active_set.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace gpmpc::qp::detail {

void ActiveGram::resize(Index max_active) { g_.setZero(max_active, max_active); }

void ActiveGram::append(Index q, const VectorXd& col, double gkk) {
  g_.col(q).head(q) = col.head(q);
  g_.row(q).head(q) = col.head(q).transpose();
  g_(q, q) = gkk;
}

void ActiveGram::remove(Index r, Index q) {
  for (Index c = r; c + 1 < q; ++c) g_.col(c).head(q) = g_.col(c + 1).head(q);
  for (Index c = r; c + 1 < q; ++c) g_.row(c).head(q - 1) = g_.row(c + 1).head(q - 1);
}

void DualActiveSet::resize(Index nc, Index n) {
  n_ = n;
  nc_ = nc;
  lower.resize(nc);
  upper.resize(nc);
  vu.resize(nc);
  v.resize(nc);
  side_.assign(static_cast<std::size_t>(nc), Side::inactive);
  ignored_.assign(static_cast<std::size_t>(nc), 0);
  const Index cap = n + 1;
  decoupled_.clear();
  decoupled_.reserve(static_cast<std::size_t>(n));
  decoupled_index_.assign(static_cast<std::size_t>(nc), -1);
  act_.assign(static_cast<std::size_t>(cap), 0);
  q_ = 0;
  Lt_.setZero(cap, cap);
  for (VectorXd* w : {&D_, &lam_, &lam_star_, &p_, &z_, &lnew_, &gcol_}) w->setZero(cap);
}

void DualActiveSet::clear_decoupled() {
  for (const DecoupledBound& d : decoupled_) {
    decoupled_index_[static_cast<std::size_t>(d.bound)] = -1;
    for (int t = 0; t < d.count; ++t) decoupled_index_[static_cast<std::size_t>(d.rows[t])] = -1;
  }
  decoupled_.clear();
}

void DualActiveSet::add_decoupled(Index k, double gkk, const Index* rows, const double* coef,
                                  int count) {
  DecoupledBound d;
  d.bound = k;
  d.gkk = gkk;
  d.count = count;
  for (int t = 0; t < count; ++t) {
    d.rows[t] = rows[t];
    d.coef[t] = coef[t];
    const Index owner = decoupled_index_[static_cast<std::size_t>(rows[t])];
    if (owner >= 0) {
      decoupled_[static_cast<std::size_t>(owner)].shared = true;
      d.shared = true;
    }
  }
  const Index index = static_cast<Index>(decoupled_.size());
  decoupled_.push_back(d);
  decoupled_index_[static_cast<std::size_t>(k)] = index;
  for (int t = 0; t < count; ++t) decoupled_index_[static_cast<std::size_t>(rows[t])] = index;
}

void DualActiveSet::finish_decoupled() {
  std::size_t kept = 0;
  for (std::size_t i = 0; i < decoupled_.size(); ++i)
    if (!decoupled_[i].shared) decoupled_[kept++] = decoupled_[i];
  decoupled_.resize(kept);  // shrinking keeps the capacity
  std::fill(decoupled_index_.begin(), decoupled_index_.end(), -1);
  for (std::size_t i = 0; i < decoupled_.size(); ++i) {
    const DecoupledBound& d = decoupled_[i];
    decoupled_index_[static_cast<std::size_t>(d.bound)] = static_cast<Index>(i);
    for (int t = 0; t < d.count; ++t)
      decoupled_index_[static_cast<std::size_t>(d.rows[t])] = static_cast<Index>(i);
  }
}

void DualActiveSet::write_active_set(ActiveSet& out) const {
  std::fill(out.bounds.begin(), out.bounds.end(), Side::inactive);
  std::fill(out.rows.begin(), out.rows.end(), Side::inactive);
  for (Index c = 0; c < q_; ++c) {
    const Index k = active(c);
    if (k < n_)
      out.bounds[static_cast<std::size_t>(k)] = side(k);
    else
      out.rows[static_cast<std::size_t>(k - n_)] = side(k);
  }
  for_each_implicit(
      [&out](Index k, Side s, double) { out.bounds[static_cast<std::size_t>(k)] = s; });
}

void DualActiveSet::reset() {
  for (DecoupledBound& d : decoupled_)
    d.violated = use_decoupled_ ? violated_side(d.bound, vu[d.bound]) : Side::inactive;
  q_ = 0;
  cached_ = -1;
  values_current_ = false;
  iterations_ = 0;
  std::fill(side_.begin(), side_.end(), Side::inactive);
  std::fill(ignored_.begin(), ignored_.end(), 0);
}

Status DualActiveSet::finish(int iterations, Status status) {
  iterations_ = iterations;
  normalize_equality_sides();
  return status;
}

void DualActiveSet::normalize_equality_sides() {
  for (Index c = 0; c < q_; ++c) {
    const Index k = active(c);
    if (!(lam_[c] < 0.0) || !is_equality(k)) continue;
    side_[static_cast<std::size_t>(k)] = side(k) == Side::upper ? Side::lower : Side::upper;
    lam_[c] = -lam_[c];
    Lt_.col(c).head(c) *= -1.0;
    Lt_.row(c).segment(c + 1, q_ - c - 1) *= -1.0;
  }
}

void DualActiveSet::solve_multipliers() {
  for (Index c = 0; c < q_; ++c) {
    const Index k = active(c);
    z_[c] = sign(side(k)) * (vu[k] - bound(k, side(k)));
  }
  ldl_solve(lam_star_);
}

void DualActiveSet::ldl_solve(VectorXd& out) {
  for (Index c = 0; c < q_; ++c) z_[c] -= Lt_.col(c).head(c).dot(z_.head(c));
  for (Index c = q_ - 1; c >= 0; --c) {
    double t = z_[c] / D_[c];
    for (Index r = c + 1; r < q_; ++r) t -= Lt_(c, r) * out[r];
    out[c] = t;
  }
}

Index DualActiveSet::blocking_multiplier(const Settings& settings, double& alpha) const {
  double lam_max = 0.0;
  for (Index c = 0; c < q_; ++c) lam_max = std::max(lam_max, lam_star_[c]);
  const double neg_tol = -settings.dual_tolerance * (1.0 + lam_max);
  Index blocking = -1;
  for (Index c = 0; c < q_; ++c) {
    if (lam_star_[c] >= neg_tol || is_equality(active(c))) continue;
    const double a = lam_[c] / (lam_[c] - lam_star_[c]);  // λ + a(λ* − λ) hits 0
    if (blocking < 0 || a < alpha) {
      alpha = a;
      blocking = c;
    }
  }
  return blocking;
}

void DualActiveSet::hold_implicit(VectorXd& values) const {
  for (const DecoupledBound& d : decoupled_) {
    if (!implicit(d)) continue;
    const double bk = bound(d.bound, d.violated);
    const double delta = bk - vu[d.bound];
    values[d.bound] = bk;
    for (int t = 0; t < d.count; ++t) values[d.rows[t]] += d.coef[t] * delta;
  }
}

bool DualActiveSet::held_by_warm_start(Index k, Side s, const ActiveSet& warm) const {
  const Index d = decoupled_index_[static_cast<std::size_t>(k)];
  if (d < 0) return false;
  const DecoupledBound& e = decoupled_[static_cast<std::size_t>(d)];
  if (e.violated != s) return false;
  for (int t = 0; t < e.count; ++t)
    if (warm.rows[static_cast<std::size_t>(e.rows[t] - n_)] != Side::inactive) return false;
  return true;
}

Index DualActiveSet::most_violated(const Settings& settings, Side& s) const {
  Index best = -1;
  double worst = 0.0;
  for (Index k = 0; k < nc_; ++k) {
    const std::size_t ks = static_cast<std::size_t>(k);
    if (side_[ks] != Side::inactive || ignored_[ks]) continue;
    const double up = scaled_excess(v[k] - upper[k], upper[k]);
    const double lo = scaled_excess(lower[k] - v[k], lower[k]);
    if (up > settings.primal_tolerance && up > worst) {
      worst = up;
      best = k;
      s = Side::upper;
    }
    if (lo > settings.primal_tolerance && lo > worst) {
      worst = lo;
      best = k;
      s = Side::lower;
    }
  }
  return best;
}

bool DualActiveSet::ignored_violated(const Settings& settings) const {
  for (Index k = 0; k < nc_; ++k) {
    if (!ignored_[static_cast<std::size_t>(k)]) continue;
    const double up = scaled_excess(v[k] - upper[k], upper[k]);
    const double lo = scaled_excess(lower[k] - v[k], lower[k]);
    if (std::max(up, lo) > settings.ignored_violation_factor * settings.primal_tolerance)
      return true;
  }
  return false;
}

}  // namespace gpmpc::qp::detail

/// \file
/// The checks of the vector data that the general QP models (qp/dense/model.hpp,
/// qp/cholmod/model.hpp) share: the linear cost f, the row bounds lower/upper, the variable
/// bounds lb/ub and the constant, laid out alike in both.
#pragma once

#include <cmath>
#include <stdexcept>
#include <string>

#include "gpmpc/qp/common.hpp"

namespace gpmpc::qp::detail {

/// Whether `qp`'s vectors fit its n and m and hold no NaN (±∞ allowed in the bounds, not in f).
/// Does not allocate or throw.
template <typename Model>
bool has_valid_vectors(const Model& qp) {
  const Index n = qp.n(), m = qp.m();
  if (qp.f.size() != n || qp.lower.size() != m || qp.upper.size() != m || qp.lb.size() != n ||
      qp.ub.size() != n)
    return false;
  return qp.f.allFinite() && !qp.lower.hasNaN() && !qp.upper.hasNaN() && !qp.lb.hasNaN() &&
         !qp.ub.hasNaN() && !std::isnan(qp.constant);
}

/// Throws std::invalid_argument "`kind`: FIELD …" for the first field has_valid_vectors()
/// refuses, naming its size or the index of its bad entry; returns if there is none.
template <typename Model>
void validate_vectors(const Model& qp, const char* kind) {
  if (has_valid_vectors(qp)) return;
  const auto fail = [kind](const std::string& what) {
    throw std::invalid_argument(std::string(kind) + ": " + what);
  };
  const auto check = [&fail](const char* field, const VectorXd& v, Index expected, bool inf_ok) {
    if (v.size() != expected)
      fail(std::string(field) + " has size " + std::to_string(v.size()) + ", expected " +
           std::to_string(expected));
    for (Index k = 0; k < v.size(); ++k)
      if (std::isnan(v[k]) || (!inf_ok && std::isinf(v[k])))
        fail(std::string(field) + " has a " + (inf_ok ? "NaN" : "NaN or infinite entry") +
             " at index " + std::to_string(k));
  };
  check("f", qp.f, qp.n(), false);
  check("lower", qp.lower, qp.m(), true);
  check("upper", qp.upper, qp.m(), true);
  check("lb", qp.lb, qp.n(), true);
  check("ub", qp.ub, qp.n(), true);
  if (std::isnan(qp.constant)) fail("constant is NaN");
}

}  // namespace gpmpc::qp::detail

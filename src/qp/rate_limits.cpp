// Input-rate limits of a stage QP (qp/rate_limits.hpp).
#include "gpmpc/qp/rate_limits.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace gpmpc::qp {

bool limits_any(const RateLimits& rates) {
  for (Index c = 0; c < rates.delta.size(); ++c)
    if (std::isfinite(rates.delta[c])) return true;
  return false;
}

Index rate_rows(const RateLimits& rates, Index horizon) {
  Index limited = 0;
  for (Index c = 0; c < rates.delta.size(); ++c) limited += std::isfinite(rates.delta[c]) ? 1 : 0;
  const Index pairs = std::max<Index>(horizon - 1, 0) + (rates.u_previous.size() > 0 ? 1 : 0);
  return limited * pairs;
}

bool same_rate_rows(const RateLimits& a, const RateLimits& b) {
  if (a.delta.size() != b.delta.size() || a.u_previous.size() != b.u_previous.size()) return false;
  for (Index c = 0; c < a.delta.size(); ++c)
    if (std::isfinite(a.delta[c]) != std::isfinite(b.delta[c])) return false;
  return true;
}

const char* rate_limits_problem(const RateLimits& rates, Index nu) {
  if (rates.delta.size() != 0 && rates.delta.size() != nu) return "delta must have size nu";
  if (rates.u_previous.size() != 0 && (rates.u_previous.size() != nu || rates.delta.size() == 0))
    return "u_previous needs delta and size nu";
  if (rates.first_move_free && rates.u_previous.size() == 0)
    return "first_move_free needs u_previous (the rows it keeps)";
  for (Index c = 0; c < rates.delta.size(); ++c)
    if (!(rates.delta[c] >= 0.0)) return "delta has a negative or NaN entry";
  if (!rates.u_previous.allFinite()) return "u_previous is not finite";
  return nullptr;
}

RateLimits lift_rate_limits(const RateLimits& rates, Index nw) {
  RateLimits lifted;
  if (rates.delta.size() == 0) return lifted;
  lifted.delta = VectorXd::Constant(nw, infinity);
  lifted.delta.head(rates.delta.size()) = rates.delta;
  lifted.first_move_free = rates.first_move_free;
  if (rates.u_previous.size() == 0) return lifted;
  lifted.u_previous = VectorXd::Zero(nw);
  lifted.u_previous.head(rates.u_previous.size()) = rates.u_previous;
  return lifted;
}

void assign_lifted_values(const RateLimits& rates, RateLimits& lifted) {
  lifted.delta.head(rates.delta.size()) = rates.delta;
  lifted.u_previous.head(rates.u_previous.size()) = rates.u_previous;
  lifted.first_move_free = rates.first_move_free;
}

bool take_rate_limits(const RateLimits& given, bool set_up, RateLimits& rates, RateLimits& lifted) {
  if (!set_up) {
    rates = given;
    return true;
  }
  if (!same_rate_rows(rates, given) || rate_limits_problem(given, rates.delta.size())) return false;
  rates.delta = given.delta;
  rates.u_previous = given.u_previous;
  rates.first_move_free = given.first_move_free;
  assign_lifted_values(rates, lifted);
  return true;
}

void validate(const RateLimits& rates, Index nu) {
  if (const char* what = rate_limits_problem(rates, nu))
    throw std::invalid_argument(std::string("rate limits: ") + what +
                                " (nu = " + std::to_string(nu) + ")");
}

}  // namespace gpmpc::qp

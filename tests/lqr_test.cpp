// The discrete LQR (mpc/lqr.hpp) against the scalar closed form, value iteration of the
// Riccati recursion (a second method), the Riccati residual, and its refusals.
#include "gpmpc/mpc/lqr.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

namespace gpmpc {
namespace {

MatrixXd scalar(double v) { return MatrixXd::Constant(1, 1, v); }

TEST(Dlqr, ScalarSystemMatchesTheClosedForm) {
  // P = q + a²P − a²b²P²/(r + b²P): b²P² + (r − a²r − qb²)P − qr = 0, the positive root.
  for (double a : {0.5, 1.0, 1.7}) {
    const double b = 0.3, q = 2.0, r = 0.1;
    const double beta = r - a * a * r - q * b * b;
    const double p = (-beta + std::sqrt(beta * beta + 4 * b * b * q * r)) / (2 * b * b);
    const LqrSolution s = dlqr(scalar(a), scalar(b), scalar(q), scalar(r));
    EXPECT_NEAR(s.cost(0, 0), p, 1e-10 * p) << "a = " << a;
    EXPECT_NEAR(s.gain(0, 0), a * b * p / (r + b * b * p), 1e-10) << "a = " << a;
    EXPECT_LT(s.spectral_radius, 1.0);
  }
}

TEST(Dlqr, RandomSystemsAgreeWithValueIterationAndSolveTheRiccatiEquation) {
  std::mt19937_64 rng(11);
  std::normal_distribution<double> normal;
  for (int trial = 0; trial < 20; ++trial) {
    const Index nx = 2 + trial % 5, nu = 1 + trial % 3;
    MatrixXd a(nx, nx), b(nx, nu), lq(nx, nx), lr(nu, nu);
    for (auto* m : {&a, &b, &lq, &lr})
      for (Index i = 0; i < m->size(); ++i) m->data()[i] = normal(rng);
    a *= 1.2 / std::sqrt(double(nx));  // often unstable
    const MatrixXd q = lq * lq.transpose() + 0.1 * MatrixXd::Identity(nx, nx);
    const MatrixXd r = lr * lr.transpose() + 0.1 * MatrixXd::Identity(nu, nu);
    const LqrSolution s = dlqr(a, b, q, r);
    // Value iteration P ← Q + AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA from P = Q converges to the same P.
    MatrixXd p = q;
    for (int it = 0; it < 20000; ++it) {
      const MatrixXd k = (r + b.transpose() * p * b).ldlt().solve(b.transpose() * p * a);
      MatrixXd next = q + a.transpose() * p * (a - b * k);
      next = 0.5 * (next + next.transpose());
      const double change = (next - p).cwiseAbs().maxCoeff();
      p = next;
      if (change < 1e-13 * p.cwiseAbs().maxCoeff()) break;
    }
    const double scale = p.cwiseAbs().maxCoeff();
    EXPECT_LT((s.cost - p).cwiseAbs().maxCoeff(), 1e-8 * scale) << "trial " << trial;
    const MatrixXd residual =
        q + a.transpose() * s.cost * a - a.transpose() * s.cost * b * s.gain - s.cost;
    EXPECT_LT(residual.cwiseAbs().maxCoeff(), 1e-9 * scale) << "trial " << trial;
    EXPECT_LE(s.riccati_residual, 1e-9);
    EXPECT_LT((a - b * s.gain).eigenvalues().cwiseAbs().maxCoeff(), 1.0);
  }
}

TEST(Dlqr, RefusesWhatHasNoStabilisingSolution) {
  // An unstable mode that the input does not reach.
  const MatrixXd a = (MatrixXd(2, 2) << 1.5, 0.0, 0.0, 0.5).finished();
  const MatrixXd b = (MatrixXd(2, 1) << 0.0, 1.0).finished();
  try {
    dlqr(a, b, MatrixXd::Identity(2, 2), scalar(1.0));
    FAIL() << "an unstabilisable pair was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("stabilisable"), std::string::npos) << e.what();
  }
}

TEST(Dlqr, RefusesInvalidArgumentsNamingThem) {
  const MatrixXd a = MatrixXd::Identity(2, 2), b = MatrixXd::Ones(2, 1);
  auto message = [](auto&& f) {
    try {
      f();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(message([&] { dlqr(a, b, MatrixXd::Identity(3, 3), scalar(1)); }).find("Q must be"),
            std::string::npos);
  EXPECT_NE(message([&] {
              dlqr(a, b, MatrixXd::Identity(2, 2), scalar(0));
            }).find("R must be positive definite"),
            std::string::npos);
  EXPECT_NE(message([&] {
              dlqr(a, b, -MatrixXd::Identity(2, 2), scalar(1));
            }).find("Q must be positive semi-definite"),
            std::string::npos);
  EXPECT_NE(message([&] {
              dlqr(a, MatrixXd::Ones(3, 1), MatrixXd::Identity(2, 2), scalar(1));
            }).find("B must be"),
            std::string::npos);
}

}  // namespace
}  // namespace gpmpc

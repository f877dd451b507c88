/// \file
/// The discrete-time LQR: a stabilising ancillary feedback K for u = μu − K(x − μx), eq. (18).
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

#include "gpmpc/fwd.hpp"

namespace gpmpc {

/// The solution of the discrete algebraic Riccati equation and its gain.
struct LqrSolution {
  MatrixXd gain;  ///< K, nu × nx: u = −Kx minimises Σ xᵀQx + uᵀRu subject to x+ = Ax + Bu.
  MatrixXd cost;  ///< P, nx × nx: the stabilising solution of the Riccati equation below.
  /// ‖P − (Q + AᵀPA − AᵀPB K)‖_max / max(1, ‖P‖_max) at the returned P.
  double riccati_residual = 0;
  double spectral_radius = 0;  ///< of A − BK (< 1: the closed loop is stable).
};

/// Discrete LQR: the stabilising solution P of
///   P = Q + AᵀPA − AᵀPB (R + BᵀPB)⁻¹ BᵀPA,   K = (R + BᵀPB)⁻¹ BᵀPA,
/// by the structure-preserving doubling algorithm (quadratic convergence; it needs no initial
/// stabilising gain). (A, B) must be stabilisable and (A, Q) detectable.
/// \param a nx × nx, \param b nx × nu, \param q nx × nx symmetric PSD, \param r nu × nu
///        symmetric positive definite (any Eigen expression, e.g. `v.asDiagonal()`).
/// \throws std::invalid_argument on sizes or weights that are not as stated, and when the
///         iteration does not reach a stabilising solution (naming the residual and the
///         closed loop's spectral radius).
inline LqrSolution dlqr(const MatrixXd& a, const MatrixXd& b, const MatrixXd& q,
                        const MatrixXd& r) {
  const Index nx = a.rows(), nu = b.cols();
  auto fail = [](const std::string& what) { throw std::invalid_argument("dlqr: " + what); };
  auto dims = [](const MatrixXd& m) {
    return std::to_string(m.rows()) + " x " + std::to_string(m.cols());
  };
  if (nx < 1 || a.cols() != nx) fail("A must be square and non-empty, got " + dims(a));
  if (b.rows() != nx || nu < 1) fail("B must be " + std::to_string(nx) + " x nu, got " + dims(b));
  if (q.rows() != nx || q.cols() != nx) fail("Q must be " + dims(a) + ", got " + dims(q));
  if (r.rows() != nu || r.cols() != nu)
    fail("R must be " + std::to_string(nu) + " x " + std::to_string(nu) + ", got " + dims(r));
  if (!a.allFinite() || !b.allFinite() || !q.allFinite() || !r.allFinite())
    fail("A, B, Q and R must be finite");
  auto symmetric = [](const MatrixXd& m) {
    return (m - m.transpose()).cwiseAbs().maxCoeff() <=
           1e-12 * std::max(1.0, m.cwiseAbs().maxCoeff());
  };
  if (!symmetric(q) || !symmetric(r)) fail("Q and R must be symmetric");
  const Eigen::LLT<MatrixXd> r_llt(r);
  if (r_llt.info() != Eigen::Success) fail("R must be positive definite");
  const double q_min =
      Eigen::SelfAdjointEigenSolver<MatrixXd>(q, Eigen::EigenvaluesOnly).eigenvalues().minCoeff();
  if (q_min < -1e-12 * std::max(1.0, q.cwiseAbs().maxCoeff()))
    fail("Q must be positive semi-definite");

  // Doubling: A_{k+1} = A_k W A_k, G_{k+1} = G_k + A_k W G_k A_kᵀ, H_{k+1} = H_k + A_kᵀ H_k W A_k
  // with W = (I + G_k H_k)⁻¹, from A_0 = A, G_0 = B R⁻¹ Bᵀ, H_0 = Q; H_k → P.
  const MatrixXd identity = MatrixXd::Identity(nx, nx);
  MatrixXd ak = a, gk = b * r_llt.solve(b.transpose()), hk = q;
  for (int k = 0; k < 100; ++k) {
    const Eigen::PartialPivLU<MatrixXd> w(identity + gk * hk);
    const MatrixXd w_a = w.solve(ak), w_g = w.solve(gk);
    const MatrixXd h_next = hk + ak.transpose() * hk * w_a;
    gk = gk + ak * w_g * ak.transpose();
    ak = ak * w_a;
    const double change = (h_next - hk).cwiseAbs().maxCoeff();
    hk = 0.5 * (h_next + h_next.transpose());
    gk = 0.5 * (gk + gk.transpose());
    if (!hk.allFinite()) break;
    if (change <= 1e-14 * std::max(1.0, hk.cwiseAbs().maxCoeff())) break;
  }

  LqrSolution s;
  s.cost = hk;
  const MatrixXd bt_p = b.transpose() * hk;
  s.gain = (r + bt_p * b).ldlt().solve(bt_p * a);
  const MatrixXd riccati = q + a.transpose() * hk * a - a.transpose() * hk * b * s.gain;
  s.riccati_residual =
      (hk - riccati).cwiseAbs().maxCoeff() / std::max(1.0, hk.cwiseAbs().maxCoeff());
  const MatrixXd closed = a - b * s.gain;
  s.spectral_radius = closed.allFinite() ? closed.eigenvalues().cwiseAbs().maxCoeff()
                                         : std::numeric_limits<double>::infinity();
  if (!hk.allFinite() || !(s.riccati_residual <= 1e-8) || !(s.spectral_radius < 1)) {
    std::ostringstream what;
    what << "no stabilising solution (Riccati residual " << s.riccati_residual
         << ", spectral radius of A - BK " << s.spectral_radius
         << "): is (A, B) stabilisable and (A, Q) detectable?";
    fail(what.str());
  }
  return s;
}

}  // namespace gpmpc

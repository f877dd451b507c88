/// \file
/// The formula of the exact moments, eq. (10a)–(10h), in the steps both of its paths take
/// (ReferenceExactMomentsTpl, FastExactMoments): the terms of each output and output pair that
/// do not depend on (μw, Σw), the geometry of Σw at each output's lengthscales, the output
/// moments (10a,d,e) around the exponentials, the exponent of (10f) and the assembly,
/// rounding bound and scaling of Σz. The layout-dependent steps (the whitening of the
/// dictionary, the exponentials, the pair reductions) are the paths' own.
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <type_traits>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/detail/cholesky.hpp"
#include "gpmpc/moments/detail/panel_kernels.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"
#include "gpmpc/moments/moments.hpp"

namespace gpmpc::detail::exact {

/// What (10) needs of one output that does not depend on (μw, Σw), and its centred
/// dictionary ζτ = xτ − μw in columns. Sized for the output's capacity.
template <typename Scalar>
struct OutputTermsTpl {
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  OutputTermsTpl(Index dim, Index capacity)
      : lambda(Vector::Zero(dim)),
        inv_lambda(Vector::Zero(dim)),
        inputs_t(Matrix::Zero(dim, capacity)),
        w(Matrix::Zero(capacity, capacity)),
        zeta_t(Matrix::Zero(dim, capacity)) {}

  /// The terms of output `o` (whose capacity fits the storage).
  void refresh(const GpOutputTpl<Scalar>& o) {
    using std::log;
    const auto& ell = o.hyperparameters().lengthscales;
    lambda = ell.cwiseProduct(ell);
    inv_lambda = lambda.cwiseInverse();
    inv_ell = ell.cwiseInverse();
    signal_variance = o.hyperparameters().signal_variance();
    log_signal_variance = log(signal_variance);
    prior_mean = o.prior_mean();
    output_scale = o.output_scale();
    scaled = !(value_of(prior_mean) == 0 && value_of(output_scale) == 1);
    const Index n = o.size();
    size = n;
    inputs_t.leftCols(n) = o.inputs().transpose();
    // (10b)'s Tr(K⁻¹C) − βᵀCβ as one reduction, sum(C ∘ (K⁻¹ − ββᵀ)), for symmetric C.
    const auto inverse = o.gram_inverse();
    const auto beta = o.beta();
    double inverse_norm = 0;  // ‖K⁻¹‖₁, the largest column sum
    for (Index c = 0; c < n; ++c) {
      double column = 0;
      for (Index r = 0; r < n; ++r) {
        w(r, c) = inverse(r, c) - beta[r] * beta[c];
        column += std::abs(value_of(inverse(r, c)));
      }
      inverse_norm = std::max(inverse_norm, column);
    }
    // A sparse output's v = L⁻¹q is as accurate as (Kuu + jitter)⁻¹ allows (0 otherwise).
    inverse_norm = std::max(inverse_norm, o.inducing_inverse_norm());
    // λmax(K) ≤ σv² + Nσg² (Gershgorin), ‖K⁻¹‖₂ ≤ ‖K⁻¹‖₁ for symmetric K.
    condition =
        (value_of(o.hyperparameters().noise_variance()) + double(n) * value_of(signal_variance)) *
        inverse_norm;
  }

  /// ζ = x − μw into zeta_t.
  void center(const Eigen::Ref<const Vector>& mean) {
    zeta_t.leftCols(size) = inputs_t.leftCols(size).colwise() - mean;
  }
  /// ζ, D × N.
  auto zeta() const { return zeta_t.leftCols(size); }
  /// Wi = Ki⁻¹ − βiβiᵀ, N × N.
  Eigen::Block<const Matrix> variance_weight() const { return w.topLeftCorner(size, size); }

  Vector lambda;         ///< Λi = diag(ℓi²)
  Vector inv_lambda;     ///< Λi⁻¹
  Vector inv_ell;        ///< Λi^{-1/2}
  double condition = 0;  ///< an upper bound of cond₂(Ki): (σv² + Nσg²)·‖Ki⁻¹‖₁
  Scalar signal_variance{0};
  Scalar log_signal_variance{0};
  Scalar prior_mean{0};    ///< mi
  Scalar output_scale{1};  ///< si
  bool scaled = false;     ///< (mi, si) ≠ (0, 1): the moments of gi are mapped onto zi
  Index size = 0;          ///< N; the matrices have room for the output's capacity
  Matrix inputs_t;         ///< D × N dictionary, one point per column (contiguous for GEMM)
  Matrix w;                ///< Wi = Ki⁻¹ − βiβiᵀ, N × N in the leading block
  Matrix zeta_t;           ///< ζτ = xτ − μw, D × N, set by center()
};

/// What one evaluation computed of output i before the pairs read it: the geometry of Σw at
/// Λi (input_geometry(), first), then qi and its terms (output_mean_terms()).
template <typename Scalar>
struct OutputEvaluationTpl {
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  // Built in place (kept in a reserved vector): a copied Eigen::LLT that never factorised
  // would copy its uninitialised status.
  OutputEvaluationTpl(Index dim, Index capacity)
      : m_llt(dim), scaled_cov(Matrix::Zero(dim, dim)), shrink(Matrix::Zero(dim, dim)) {
    size_for(capacity);
  }
  /// Storage for a dictionary of up to `capacity` points (zero-padded to SIMD rows).
  void size_for(Index capacity) {
    q.setZero(padded_rows(capacity));
    beta_q.setZero(padded_rows(capacity));
    whitened_q.setZero(capacity);
  }

  CholeskyTpl<Scalar> m_llt;  ///< of Mi = Λi^{-1/2}ΣwΛi^{-1/2} + I
  Matrix scaled_cov;          ///< Λi^{-1/2}ΣwΛi^{-1/2}, then Mi⁻¹ of it
  Matrix shrink;  ///< Pi = Λi⁻¹ − (Σw + Λi)⁻¹ = Λi⁻¹Σw(Σw + Λi)⁻¹, O(Σw)
  Scalar half_log_det{0};       ///< ½ log det Mi = ½ log det(ΣwΛi⁻¹ + I)
  Vector q;                     ///< qτ of (10a), zero-padded
  Vector beta_q;                ///< βτ qτ, zero-padded
  Vector whitened_q;            ///< L⁻¹q, L the Cholesky factor of Ki
  Scalar expected_variance{0};  ///< σg² − qᵀKi⁻¹q
  double spread = 0;            ///< ρ = Tr(ΣwΛi⁻¹), which bounds |r| of (10f) − (10a)
  double mean_mass = 0;         ///< Σ|βτ qτ|, the scale of the rounding of μz,i
};

/// The outputs (i, j ≥ i) of a pair and what its exponent needs of their lengthscales.
template <typename Scalar>
struct PairGeometryTpl {
  using Vector = VectorX<Scalar>;

  PairGeometryTpl(Index i, Index j, Index dim)
      : i(i), j(j), d(Vector::Zero(dim)), s_i(Vector::Zero(dim)), s_j(Vector::Zero(dim)) {}

  /// From the terms of outputs i and j.
  void refresh(const OutputTermsTpl<Scalar>& a, const OutputTermsTpl<Scalar>& b) {
    using std::sqrt;
    for (Index k = 0; k < d.size(); ++k) d[k] = sqrt(a.inv_lambda[k] + b.inv_lambda[k]);
    s_i = a.inv_lambda.cwiseQuotient(d);
    s_j = b.inv_lambda.cwiseQuotient(d);
  }

  Index i = 0, j = 0;  ///< i ≤ j
  Vector d;            ///< Λij^{1/2} = (Λi⁻¹ + Λj⁻¹)^{1/2}
  Vector s_i, s_j;     ///< Λi⁻¹Λij^{-1/2}, Λj⁻¹Λij^{-1/2}
};

/// The workspace of the output moments (10a,d,e).
template <typename Scalar>
struct OutputWorkspaceTpl {
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  OutputWorkspaceTpl(Index dim, Index n_max)
      : cov_plus_lambda(Matrix::Zero(dim, dim)),
        cov_plus_lambda_llt(dim),
        whitened_zeta(Matrix::Zero(dim, n_max)),
        beta_q(Vector::Zero(padded_rows(n_max))),
        gain(Vector::Zero(dim)) {}

  Matrix cov_plus_lambda;                   ///< Σw + Λi
  CholeskyTpl<Scalar> cov_plus_lambda_llt;  ///< its Cholesky factor L
  Matrix whitened_zeta;                     ///< L⁻¹ζ, D × max N (column layout)
  Vector beta_q;                            ///< βτ qτ of (10a), padded max N
  Vector gain;                              ///< (Σw + Λi)⁻¹ Σ_τ βτ qτ ζτ, D
};

/// The workspace of the pair forms and the exponent of (10f).
template <typename Scalar>
struct PairWorkspaceTpl {
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;

  PairWorkspaceTpl(Index dim, Index n_max)
      : scaled_cov(Matrix::Zero(dim, dim)),
        m(Matrix::Zero(dim, dim)),
        m_llt(dim),
        g(Matrix::Zero(dim, dim)),
        self_form(Matrix::Zero(dim, dim)),
        cross_form(Matrix::Zero(dim, dim)),
        other_self_form(Matrix::Zero(dim, dim)),
        self_form_zeta(Matrix::Zero(dim, n_max)),
        cross_zeta(Matrix::Zero(dim, n_max)),
        row(Vector::Zero(n_max)),
        col(Vector::Zero(n_max)) {}

  Matrix scaled_cov;          ///< DΣwD, D = Λij^{1/2}
  Matrix m;                   ///< M = DΣwD + I
  CholeskyTpl<Scalar> m_llt;  ///< its Cholesky factor
  Matrix g;                   ///< G = M⁻¹(DΣwD), symmetrised
  Matrix self_form;           ///< Hii − Λi⁻¹ (or Hjj − Λj⁻¹)
  Matrix cross_form;          ///< Hij = Λi⁻¹ Rij⁻¹Σw Λj⁻¹
  Matrix other_self_form;     ///< Hjj − Λj⁻¹, when both are needed at once
  Matrix self_form_zeta;      ///< (Hii − Λi⁻¹)ζ, D × max N
  Matrix cross_zeta;          ///< Hij ζj, D × max N
  Vector row, col;            ///< the exponent's terms in τ and in τ', max N
};

/// The geometry of Σw at output t's lengthscales into e, before anything reads it:
/// Mi = Λi^{-1/2}ΣwΛi^{-1/2} + I, ½ log det Mi and Pi = Λi^{-1/2}Mi⁻¹(Λi^{-1/2}ΣwΛi^{-1/2})
/// Λi^{-1/2} = Λi⁻¹ − (Σw + Λi)⁻¹, formed without that difference so that it keeps its
/// relative accuracy as Σw → 0 (it enters r of (10f) − (10a), docs/method.md §3). False if
/// Mi is not positive definite.
template <typename Scalar>
bool input_geometry(const OutputTermsTpl<Scalar>& t, const MatrixX<Scalar>& input_cov,
                    OutputEvaluationTpl<Scalar>& e) {
  const Index dim = input_cov.rows();
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r)
      e.scaled_cov(r, c) = t.inv_ell[r] * input_cov(r, c) * t.inv_ell[c];
  e.shrink = e.scaled_cov;
  e.shrink.diagonal().array() += Scalar(1);
  if (!e.m_llt.compute(e.shrink)) return false;
  e.half_log_det = e.m_llt.half_log_det();
  e.spread = 0;
  for (Index d = 0; d < dim; ++d) e.spread += value_of(e.scaled_cov(d, d));
  e.m_llt.solve_in_place(e.scaled_cov);
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r)
      e.shrink(r, c) =
          t.inv_ell[r] * half_sum(e.scaled_cov(r, c), e.scaled_cov(c, r)) * t.inv_ell[c];
  return true;
}

/// (10a,d,e) of an output without a dictionary, its prior: E[g] = 0, Cov(w, g) = 0,
/// Var(g) = σg².
template <typename Scalar>
void prior_moments(Index i, const OutputTermsTpl<Scalar>& t, OutputEvaluationTpl<Scalar>& e,
                   MomentsTpl<Scalar>& out) {
  out.mean[i] = Scalar(0);
  out.cross_cov.col(i).setZero();
  out.cross_gain.col(i).setZero();
  e.expected_variance = t.signal_variance;
  e.mean_mass = 0;
}

/// The Cholesky factor of Σw + Λi into ws (SPD even for singular Σw), which whitens (10a,e):
/// det(ΣwΛi⁻¹ + I) = det Mi, ζᵀ(Σw + Λi)⁻¹ζ = ‖L⁻¹ζ‖². False if it is not positive definite.
template <typename Scalar>
bool factor_input_at(const OutputTermsTpl<Scalar>& t, const MatrixX<Scalar>& input_cov,
                     OutputWorkspaceTpl<Scalar>& ws) {
  ws.cov_plus_lambda = input_cov;
  ws.cov_plus_lambda.diagonal() += t.lambda;
  return ws.cov_plus_lambda_llt.compute(ws.cov_plus_lambda);
}

/// log(σ² det(ΣwΛi⁻¹ + I)^(−½)), the constant of qτ = exp(log c − ½‖L⁻¹ζτ‖²) in (10a).
template <typename Scalar>
Scalar log_amplitude(const OutputTermsTpl<Scalar>& t, const OutputEvaluationTpl<Scalar>& e) {
  return t.log_signal_variance - e.half_log_det;
}

/// x ← L⁻¹x for the leading N entries of x, L (N × N) lower triangular and column-major,
/// and returns ‖L⁻¹x‖². Column by column: each step is an axpy down a contiguous column of L
/// (vectorised for double), and a dictionary of 30 points is solved in less than Eigen's
/// blocked triangular solve takes to set up.
template <typename Lower, typename Scalar>
Scalar lower_solve_squared_norm(const Lower& l, VectorX<Scalar>& x) {
  const Index n = l.rows();
  Scalar norm(0);
  for (Index k = 0; k < n; ++k) {
    x[k] /= l(k, k);
    const Scalar xk = x[k];
    norm += xk * xk;
    const Index below = n - k - 1;
    if constexpr (std::is_same_v<Scalar, double>) {
      x.segment(k + 1, below).noalias() -= xk * l.col(k).tail(below);
    } else {
      for (Index r = k + 1; r < n; ++r) x[r] -= l(r, k) * xk;
    }
  }
  return norm;
}

/// With qτ in ws.beta_q (N entries): qi, βi ∘ qi and σg² − qiᵀKi⁻¹qi (σg² − qiᵀQiqi for a
/// sparse output) into e, μg,i into
/// out.mean[i]; ws.beta_q becomes βi ∘ qi, the weights of (10d).
template <typename Scalar>
void output_mean_terms(Index i, const GpOutputTpl<Scalar>& o, const OutputTermsTpl<Scalar>& t,
                       OutputEvaluationTpl<Scalar>& e, OutputWorkspaceTpl<Scalar>& ws,
                       MomentsTpl<Scalar>& out) {
  const Index n = t.size;
  auto beta_q = ws.beta_q.head(n);
  // qτ, and βτ qτ (the mean's terms) in place, in one pass.
  const auto beta = o.beta();
  e.mean_mass = 0;
  for (Index k = 0; k < n; ++k) {
    e.q[k] = e.whitened_q[k] = beta_q[k];
    beta_q[k] *= beta[k];
    e.beta_q[k] = beta_q[k];
    e.mean_mass += std::abs(value_of(beta_q[k]));
  }
  // E[σ²(w)] + Var[μ(w)] = σg² − qᵀK⁻¹q − sum(C ∘ W): the first two terms as the posterior
  // variance at a point is computed, by a triangular solve (no explicit K⁻¹ meets q).
  e.expected_variance = t.signal_variance;
  e.expected_variance -= lower_solve_squared_norm(o.cholesky_lower(), e.whitened_q);
  if (o.sparse()) e.expected_variance += o.inducing_correction(e.whitened_q.head(n));
  out.mean[i] = beta_q.sum();
}

/// (10d) from ws.gain = Σ_τ βτ qτ ζτ: Σwz[:, i] = Σw (Σw + Λi)⁻¹ ws.gain, and the gain.
template <typename Scalar>
void output_cross_moments(Index i, const MatrixX<Scalar>& input_cov, OutputWorkspaceTpl<Scalar>& ws,
                          MomentsTpl<Scalar>& out) {
  ws.cov_plus_lambda_llt.solve_in_place(ws.gain);
  out.cross_gain.col(i) = ws.gain;
  out.cross_cov.col(i).noalias() = input_cov.lazyProduct(ws.gain);
}

/// Hij of the pair p into ws.cross_form, G into ws.g and log c of (10f) into log_c, after
/// input_geometry() of both outputs (ea, eb). False if M is not positive definite.
template <typename Scalar>
bool pair_forms(const PairGeometryTpl<Scalar>& p, const OutputEvaluationTpl<Scalar>& ea,
                const OutputEvaluationTpl<Scalar>& eb, const MatrixX<Scalar>& input_cov,
                PairWorkspaceTpl<Scalar>& ws, Scalar& log_c) {
  const Index dim = input_cov.rows();
  // Symmetric forms with D = Λij^{1/2}, M = DΣwD + I (SPD): det Rij = det M and
  // Rij⁻¹Σw = D⁻¹GD⁻¹ with G = I − M⁻¹ = M⁻¹(DΣwD), so no inverse of Σw is needed.
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r) ws.scaled_cov(r, c) = p.d[r] * input_cov(r, c) * p.d[c];
  ws.m = ws.scaled_cov;
  ws.m.diagonal().array() += Scalar(1);
  if (!ws.m_llt.compute(ws.m)) return false;
  const Scalar half_log_det_m = ws.m_llt.half_log_det();
  ws.g = ws.scaled_cov;
  ws.m_llt.solve_in_place(ws.g);  // symmetric up to rounding
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < c; ++r) ws.g(r, c) = ws.g(c, r) = half_sum(ws.g(r, c), ws.g(c, r));

  // r = log Qij(τ, τ') − log qiτ − log qjτ' = row(τ) + col(τ') + ζτᵀ Hij ζτ', with ξ of
  // (10h) expanded and (10a) taken off: Hij = Λi⁻¹ Rij⁻¹Σw Λj⁻¹,
  // row(τ) = c0 + ½ζτᵀ(Hii − Pi)ζτ, col(τ') = ½ζτ'ᵀ(Hjj − Pj)ζτ', c0 = ½log(det Mi det Mj /
  // det M); every term is O(Σw), so e^r − 1 keeps its digits where Qij ≈ qiqjᵀ.
  log_c = ea.half_log_det;
  log_c += eb.half_log_det;
  log_c -= half_log_det_m;
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r) ws.cross_form(r, c) = p.s_i[r] * ws.g(r, c) * p.s_j[c];
  return true;
}

/// S G S − Pi of output e into `form` (D × D), S = diag(s), G of pair_forms().
template <typename Scalar>
void self_form(const VectorX<Scalar>& s, const OutputEvaluationTpl<Scalar>& e,
               const MatrixX<Scalar>& g, MatrixX<Scalar>& form) {
  const Index dim = s.size();
  for (Index c = 0; c < dim; ++c)
    for (Index r = 0; r < dim; ++r) form(r, c) = s[r] * g(r, c) * s[c];
  form -= e.shrink;
}

/// ½ζτᵀ(S G S − Pi)ζτ for every column τ of z (D × N), S = diag(s), into `term` (size N).
template <typename Scalar, typename Zeta>
void half_quadratic_form(const VectorX<Scalar>& s, const OutputEvaluationTpl<Scalar>& e,
                         const Zeta& z, PairWorkspaceTpl<Scalar>& ws,
                         Eigen::Ref<typename PairWorkspaceTpl<Scalar>::Vector> term) {
  const Index n = z.cols(), dim = z.rows();
  self_form(s, e, ws.g, ws.self_form);
  auto pz = ws.self_form_zeta.leftCols(n);
  multiply_into(pz, ws.self_form, z);
  if (dim <= small_dim_max) {  // a column-wise reduction of D ≤ 4 rows: plain loops
    for (Index k = 0; k < n; ++k) {
      Scalar sum = z(0, k) * pz(0, k);
      for (Index d = 1; d < dim; ++d) sum += z(d, k) * pz(d, k);
      term[k] = Scalar(0.5) * sum;
    }
  } else {
    term = Scalar(0.5) * (z.array() * pz.array()).colwise().sum().transpose();
  }
}

/// input_geometry() of every output (`terms`, into `evaluations`): false if one is not
/// positive definite.
template <typename Terms, typename Evaluations, typename Matrix>
bool input_geometries(const Terms& terms, const Matrix& input_cov, Evaluations& evaluations) {
  for (std::size_t i = 0; i < terms.size(); ++i)
    if (!input_geometry(terms[i], input_cov, evaluations[i])) return false;
  return true;
}

/// Σz of (10b,c) from the reduction s of pair (i, j): σg² − qᵀK⁻¹q − s for i = j, with
/// s = sum(Cii ∘ Wi), and s = βiᵀ Cij βj otherwise.
template <typename Scalar>
void assemble_covariance(Index i, Index j, const Scalar& s, const OutputEvaluationTpl<Scalar>& ei,
                         MomentsTpl<Scalar>& out) {
  if (i == j) {
    Scalar v = ei.expected_variance;
    v -= s;
    out.cov(i, i) = v;
  } else {
    out.cov(i, j) = s;
    out.cov(j, i) = s;
  }
}

/// The rounding bound of every entry of Σz beyond the point posterior's (docs/method.md §3),
/// in the units of g: that of Σz,ii into out.variance_error_bound; whether each is within
/// kMomentAccuracyTolerance of its scale, Σz,ii for a variance, √(Σz,ii Σz,jj) for a
/// covariance.
/// `terms` and `evaluations` hold the outputs' OutputTermsTpl and OutputEvaluationTpl.
template <typename Terms, typename Evaluations, typename Scalar>
bool rounding_resolved(const Terms& terms, const Evaluations& evaluations, Index dim,
                       MomentsTpl<Scalar>& out) {
  constexpr double eps = std::numeric_limits<double>::epsilon();
  const auto nz = static_cast<Index>(terms.size());
  const double d = double(dim);
  auto variance = [&](Index i) { return std::max(value_of(out.cov(i, i)), 0.0); };
  auto at = [](const auto& v, Index i) -> const auto& { return v[static_cast<std::size_t>(i)]; };
  bool resolved = true;
  for (Index i = 0; i < nz; ++i) {
    const double sg2 = value_of(at(terms, i).signal_variance), mu = value_of(out.mean[i]);
    const double bound =
        eps * (8 * d * (sg2 + mu * mu) + at(terms, i).condition * sg2 * at(evaluations, i).spread);
    out.variance_error_bound[i] = bound;
    resolved &= bound <= kMomentAccuracyTolerance * variance(i);
  }
  for (Index i = 0; i < nz; ++i)
    for (Index j = i + 1; j < nz; ++j) {
      const auto& a = at(evaluations, i);
      const auto& b = at(evaluations, j);
      const double mu = std::abs(value_of(out.mean[i]) * value_of(out.mean[j]));
      const double bound =
          eps * (8 * d * mu + a.mean_mass * b.mean_mass * std::max(a.spread, b.spread));
      resolved &= bound <= kMomentAccuracyTolerance * std::sqrt(variance(i) * variance(j));
    }
  return resolved;
}

/// The moments of z from those of g for the outputs with a prior mean or scale (zi = mi +
/// si·gi, MomentEvaluatorTpl's class comment): row and column i of Σ scaled by si scale Σii
/// by si² and Σij by si sj. In steps on copies, as in half_sum().
/// `terms` holds the outputs' OutputTermsTpl.
template <typename Terms, typename Scalar>
void map_scaled_outputs(const Terms& terms, Index dim, MomentsTpl<Scalar>& out) {
  const auto nz = static_cast<Index>(terms.size());
  for (Index i = 0; i < nz; ++i) {
    const OutputTermsTpl<Scalar>& t = terms[static_cast<std::size_t>(i)];
    if (!t.scaled) continue;
    Scalar s = t.output_scale, m = t.prior_mean;
    out.mean[i] *= s;
    out.mean[i] += m;
    for (Index d = 0; d < dim; ++d) {
      out.cross_cov(d, i) *= s;
      out.cross_gain(d, i) *= s;
    }
    for (Index j = 0; j < nz; ++j) {
      out.cov(i, j) *= s;
      out.cov(j, i) *= s;
    }
    out.variance_error_bound[i] *= value_of(s) * value_of(s);
  }
}

/// The end of an evaluation with Σz assembled: its rounding bound, then the moments of z from
/// those of g; success, or inaccurate where the bound exceeds its tolerance.
template <typename Terms, typename Evaluations, typename Scalar>
MomentStatus finish(const Terms& terms, const Evaluations& evaluations, Index dim,
                    MomentsTpl<Scalar>& out) {
  const bool resolved = rounding_resolved(terms, evaluations, dim, out);
  map_scaled_outputs(terms, dim, out);
  return resolved ? MomentStatus::success : MomentStatus::inaccurate;
}

}  // namespace gpmpc::detail::exact

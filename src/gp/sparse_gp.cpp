// Sparse (inducing-point) GPs: the VFE bound and the FITC likelihood, their analytic gradients
// and the posterior (the training is in sparse_training.cpp).
//
// Notation. L is the Cholesky factor of Kuu + jitter, V = L⁻¹Kuf (column i belongs to row i
// of the data), qᵢ = ‖vᵢ‖² = Qff,ᵢᵢ, dᵢ = σg² − qᵢ, λ the diagonal of Λ, B = I + VΛ⁻¹Vᵀ = L_B
// L_Bᵀ, C = Qff + Λ the model's covariance. Woodbury:
//   C⁻¹ = Λ⁻¹ − Λ⁻¹Vᵀ B⁻¹ VΛ⁻¹,   log det C = log det B + Σ log λᵢ,
//   yᵀC⁻¹y = yᵀΛ⁻¹y − ‖L_B⁻¹ h‖²,  h = VΛ⁻¹y,
//   V C⁻¹ = B⁻¹VΛ⁻¹,   so α = C⁻¹y has Vα = B⁻¹h =: w, and P = Kuu⁻¹Kuf = L⁻ᵀV has Pα = L⁻ᵀw.
//
// Gradient. With W = C⁻¹ − ααᵀ, the Gaussian part changes by −½ tr(W dC). The objective
// depends on Kuu and Kuf through Qff, and on qᵢ also directly, with ∂F/∂qᵢ = rᵢ:
//   VFE:  rᵢ = 1/(2σv²) (the trace term),   FITC: rᵢ = ½Wᵢᵢ (through λᵢ = dᵢ + σv²),
// and ∂F/∂kff,ᵢ = −rᵢ. Differentiating Qff = Kfu Kuu⁻¹ Kuf and qᵢ = kᵢᵀKuu⁻¹kᵢ gives
//   dF = Σₘᵢ Hₘᵢ dKufₘᵢ + tr(Guu dKuu) − Σᵢ rᵢ dkff,ᵢ + (∂F/∂σv²) dσv²,
//   H = −P(W − 2R) = −L⁻ᵀ(B⁻¹VΛ⁻¹ − 2VR) + (Pα)αᵀ                      (M × N),
//   Guu = ½P(W − 2R)Pᵀ = ½L⁻ᵀ(I − B⁻¹ − 2VRVᵀ)L⁻¹ − ½(Pα)(Pα)ᵀ           (M × M),
//   ∂F/∂σv² = −½ Σ Wᵢᵢ (+ Σ dᵢ/(2σv⁴) for VFE),   Wᵢᵢ = 1/λᵢ − ‖L_B⁻¹vᵢ/λᵢ‖² − αᵢ²,
// with R = diag(r); for VFE VRVᵀ = (B − I)/2. The chain rule through the SE kernel then costs
// O(N M D). H is formed block by block of rows and never stored whole.
//
// Two passes over blocks of rows: the first accumulates B, h and the scalar sums (the
// objective); the second, which needs L_B and w, recomputes each block's kernel and V and
// accumulates the gradient. Recomputing costs one kernel block and one triangular solve per
// block (about a fifth of the work) and keeps the memory O(M² + block · M) at any N.
//
// The O(N M²) work goes to BLAS (OpenBLAS): triangular solves with M × block right-hand sides
// and rank-block updates, an order of magnitude faster than Eigen's portable kernels.
#include "gpmpc/gp/sparse_gp.hpp"

#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "training_box.hpp"

extern "C" {
void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
void dtrsm_(const char* side, const char* uplo, const char* transa, const char* diag, const int* m,
            const int* n, const double* alpha, const double* a, const int* lda, double* b,
            const int* ldb);
void dsyrk_(const char* uplo, const char* trans, const int* n, const int* k, const double* alpha,
            const double* a, const int* lda, const double* beta, double* c, const int* ldc);
void dgemm_(const char* transa, const char* transb, const int* m, const int* n, const int* k,
            const double* alpha, const double* a, const int* lda, const double* b, const int* ldb,
            const double* beta, double* c, const int* ldc);
}

namespace gpmpc {
namespace {

constexpr double kLog2Pi = 1.8378770664093454835606594728112;
// Rows per block: M × 1024 panels keep BLAS-3 efficient, and a few of them fit in cache.
constexpr Index kBlockRows = 1024;

int blas_int(Index n) { return static_cast<int>(n); }

/// a ← its lower Cholesky factor (zero above the diagonal).
/// \throws std::runtime_error naming `what` if a is not positive definite.
void cholesky_in_place(MatrixXd& a, const char* what) {
  const int n = blas_int(a.rows());
  int info = 0;
  dpotrf_("L", &n, a.data(), &n, &info);
  if (info != 0)
    throw std::runtime_error(std::string(what) + " is not positive definite (LAPACK dpotrf info " +
                             std::to_string(info) + ")");
  a.triangularView<Eigen::StrictlyUpper>().setZero();
}

/// b ← L⁻¹b, or L⁻ᵀb if `transpose`, for lower-triangular L (M × M) and b (M × n).
void solve_lower(const MatrixXd& l, MatrixXd& b, bool transpose) {
  const int m = blas_int(b.rows()), n = blas_int(b.cols());
  const double one = 1;
  dtrsm_("L", "L", transpose ? "T" : "N", "N", &m, &n, &one, l.data(), &m, b.data(), &m);
}

/// b ← b L⁻¹ for lower-triangular L (M × M) and b (n × M).
void solve_lower_from_right(const MatrixXd& l, MatrixXd& b) {
  const int m = blas_int(b.rows()), n = blas_int(b.cols());
  const double one = 1;
  dtrsm_("R", "L", "N", "N", &m, &n, &one, l.data(), &n, b.data(), &m);
}

/// Lower triangle of c ← c + a aᵀ, a M × n.
void add_outer_lower(MatrixXd& c, const MatrixXd& a) {
  const int m = blas_int(a.rows()), n = blas_int(a.cols());
  const double one = 1;
  dsyrk_("L", "N", &m, &n, &one, a.data(), &m, &one, c.data(), &m);
}

/// c ← c + a bᵀ, a and b M × n.
void add_product_transposed(MatrixXd& c, const MatrixXd& a, const MatrixXd& b) {
  const int m = blas_int(a.rows()), n = blas_int(a.cols());
  const double one = 1;
  dgemm_("N", "T", &m, &m, &n, &one, a.data(), &m, b.data(), &m, &one, c.data(), &m);
}

MatrixXd symmetric_from_lower(const MatrixXd& lower) {
  MatrixXd s = lower.selfadjointView<Eigen::Lower>();
  return s;
}

/// Inputs divided by the lengthscales, column-major so that a column (one input dimension of
/// every point) is contiguous.
MatrixXd scaled(const Eigen::Ref<const RowMatrixX<double>>& x, const SeArdHyperparameters& h) {
  return x * h.lengthscales.cwiseInverse().asDiagonal();
}

/// k ← [σg² exp(−½‖uₘ − xᵢ‖²)]ₘᵢ for the scaled inducing inputs u (M × D) and the scaled rows
/// [first, first + k.cols()) of x. The differences are formed directly, not from the norms:
/// no cancellation when a row is close to an inducing input.
void cross_kernel(const MatrixXd& u, const MatrixXd& x, Index first, double signal_variance,
                  MatrixXd& k) {
  k.setZero();
  for (Index i = 0; i < k.cols(); ++i)
    for (Index d = 0; d < u.cols(); ++d)
      k.col(i).array() += (u.col(d).array() - x(first + i, d)).square();
  k = signal_variance * (-0.5 * k.array()).exp();
}

void check_shapes(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                  const Eigen::Ref<const VectorXd>& targets,
                  const Eigen::Ref<const RowMatrixX<double>>& inducing,
                  const SeArdHyperparameters& hyper) {
  detail::check_data(inputs, targets);
  hyper.validate();
  if (hyper.input_dim() != inputs.cols())
    throw std::invalid_argument("lengthscales has " + std::to_string(hyper.input_dim()) +
                                " entries but inputs have " + std::to_string(inputs.cols()) +
                                " columns");
  if (!(hyper.noise_std > 0))
    throw std::invalid_argument(
        "noise_std must be > 0 for a sparse GP (its noise covariance is inverted)");
  if (inducing.rows() < 1) throw std::invalid_argument("no inducing inputs (M must be >= 1)");
  if (inducing.cols() != inputs.cols())
    throw std::invalid_argument("inducing inputs have " + std::to_string(inducing.cols()) +
                                " columns but inputs have " + std::to_string(inputs.cols()));
  if (!inducing.allFinite()) throw std::invalid_argument("inducing inputs contain NaN or Inf");
}

/// The sparse objective of one data set at one θ and U: the first pass (factors and value) at
/// construction, the second (gradient) on request.
class SparseObjective {
 public:
  SparseObjective(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                  const Eigen::Ref<const VectorXd>& targets,
                  const Eigen::Ref<const RowMatrixX<double>>& inducing,
                  const SeArdHyperparameters& hyper, SparseApproximation approximation)
      : y_(targets),
        hyper_(hyper),
        fitc_(approximation == SparseApproximation::fitc),
        n_(inputs.rows()),
        m_(inducing.rows()),
        sf2_(hyper.signal_variance()),
        sn2_(hyper.noise_variance()),
        x_(scaled(inputs, hyper)),
        u_(scaled(inducing, hyper)) {
    factorize_inducing();
    first_pass();
  }

  /// The VFE bound or the FITC log likelihood.
  double value() const {
    const double data_fit = weighted_targets_ - bc_.squaredNorm();  // yᵀC⁻¹y
    const double log_det = 2.0 * chol_b_.diagonal().array().log().sum() + log_lambda_sum_;
    double f = -0.5 * data_fit - 0.5 * log_det - 0.5 * double(n_) * kLog2Pi;
    if (!fitc_) f -= trace_ / (2.0 * sn2_);  // tr(Kff − Qff)/(2σv²)
    return f;
  }

  /// The second pass: ∂/∂ log θ into `hyper_gradient` (D + 2) and ∂/∂U into
  /// `inducing_gradient` (M × D), either may be null.
  void gradient(VectorXd* hyper_gradient, RowMatrixX<double>* inducing_gradient) const {
    const Index dim = u_.cols();
    Gradient g{0, VectorXd::Zero(dim), MatrixXd::Zero(m_, dim), 0, 0};
    const VectorXd pa = pa_vector();  // Pα = L⁻ᵀw
    MatrixXd vrv = MatrixXd::Zero(m_, m_);
    MatrixXd k(m_, 0), v, z, r_v;
    for (Index first = 0; first < n_; first += kBlockRows) {
      const Index rows = std::min(kBlockRows, n_ - first);
      k.resize(m_, rows);
      cross_kernel(u_, x_, first, sf2_, k);
      v = k;
      solve_lower(chol_uu_, v, false);  // V block
      const VectorXd lambda = lambda_.segment(first, rows);
      const VectorXd alpha = (y_.segment(first, rows) - v.transpose() * w_).cwiseQuotient(lambda);
      z = v * lambda.cwiseInverse().asDiagonal();
      solve_lower(chol_b_, z, false);  // L_B⁻¹VΛ⁻¹
      const VectorXd w_diag =
          lambda.cwiseInverse() - z.colwise().squaredNorm().transpose() - alpha.cwiseAbs2();
      g.w_trace += w_diag.sum();
      VectorXd r(rows);
      for (Index i = 0; i < rows; ++i)
        r[i] = !fitc_ ? 0.5 / sn2_ : (difference_[first + i] > 0 ? 0.5 * w_diag[i] : 0.0);
      g.r_sum += r.sum();
      solve_lower(chol_b_, z, true);  // B⁻¹VΛ⁻¹
      r_v = v * r.asDiagonal();
      if (fitc_) add_product_transposed(vrv, r_v, v);
      z -= 2.0 * r_v;
      solve_lower(chol_uu_, z, true);  // L⁻ᵀ(B⁻¹VΛ⁻¹ − 2VR)
      // E = H ∘ Kuf, H = −L⁻ᵀ(B⁻¹VΛ⁻¹ − 2VR) + (Pα)αᵀ; overwrites z.
      z = ((pa * alpha.transpose() - z).array() * k.array()).matrix();
      add_cross_kernel_terms(z, first, g);
    }
    if (!fitc_) vrv = 0.5 * (b_ - MatrixXd::Identity(m_, m_));
    add_inducing_kernel_terms(inducing_weight(vrv, pa), g);

    if (hyper_gradient) {
      VectorXd& out = *hyper_gradient;
      out.resize(dim + 2);
      out[0] = 2.0 * g.signal - 2.0 * sf2_ * g.r_sum;  // the last: kff = σg² at every row
      out.segment(1, dim) = g.lengthscale;
      double noise = -0.5 * g.w_trace;  // ∂F/∂σv²
      if (!fitc_) noise += trace_ / (2.0 * sn2_ * sn2_);
      out[dim + 1] = 2.0 * sn2_ * noise;
    }
    if (inducing_gradient) *inducing_gradient = g.inducing;
  }

  /// The posterior the factors define.
  SparsePosterior posterior(const Eigen::Ref<const RowMatrixX<double>>& inducing,
                            SparseApproximation approximation) const {
    SparsePosterior p;
    p.hyperparameters = hyper_;
    p.approximation = approximation;
    p.inducing = inducing;
    p.beta = pa_vector();  // β = Σ Kuf Λ⁻¹ y = L⁻ᵀB⁻¹h = Pα
    p.chol_inducing = chol_uu_;
    p.chol_b = chol_b_;
    MatrixXd q = MatrixXd::Identity(m_, m_) - b_inverse();  // I − B⁻¹
    solve_lower(chol_uu_, q, true);                         // L⁻ᵀ(I − B⁻¹)
    solve_lower_from_right(chol_uu_, q);                    // L⁻ᵀ(I − B⁻¹)L⁻¹
    p.variance_weight = 0.5 * (q + q.transpose());
    return p;
  }

 private:
  /// What the second pass accumulates: ½ ∂F/∂ log σg through Kuf and Kuu, ∂F/∂ log ℓ, ∂F/∂U
  /// (in the units of the inputs), Σ Wᵢᵢ and Σ rᵢ.
  struct Gradient {
    double signal;
    VectorXd lengthscale;
    MatrixXd inducing;
    double w_trace, r_sum;
  };

  void factorize_inducing() {
    kuu_.resize(m_, m_);
    for (Index j = 0; j < m_; ++j)
      for (Index i = 0; i < m_; ++i)
        kuu_(i, j) = sf2_ * std::exp(-0.5 * (u_.row(i) - u_.row(j)).squaredNorm());
    chol_uu_ = kuu_;
    chol_uu_.diagonal().array() += kInducingJitter * sf2_;
    cholesky_in_place(chol_uu_, "Kuu + jitter (the inducing inputs' Gram matrix)");
  }

  // B, h and the sums of the objective, block by block.
  void first_pass() {
    lambda_.resize(n_);
    difference_.resize(n_);
    b_ = MatrixXd::Zero(m_, m_);
    VectorXd h = VectorXd::Zero(m_);
    MatrixXd v(m_, 0);
    for (Index first = 0; first < n_; first += kBlockRows) {
      const Index rows = std::min(kBlockRows, n_ - first);
      v.resize(m_, rows);
      cross_kernel(u_, x_, first, sf2_, v);
      solve_lower(chol_uu_, v, false);  // V = L⁻¹Kuf
      for (Index i = 0; i < rows; ++i) {
        // dᵢ = κ(xᵢ, xᵢ) − qᵢ ≥ 0 exactly; rounding can make it a little negative, which FITC,
        // dividing by λᵢ = dᵢ + σv², must not see.
        const double d = sf2_ - v.col(i).squaredNorm();
        difference_[first + i] = d;
        lambda_[first + i] = fitc_ ? std::max(d, 0.0) + sn2_ : sn2_;
      }
      const auto lambda = lambda_.segment(first, rows);
      const auto y = y_.segment(first, rows);
      h.noalias() += v * y.cwiseQuotient(lambda);
      weighted_targets_ += y.cwiseAbs2().cwiseQuotient(lambda).sum();
      log_lambda_sum_ += lambda.array().log().sum();
      trace_ += difference_.segment(first, rows).sum();
      v.array().rowwise() /= lambda.cwiseSqrt().transpose().array();  // VΛ^−½
      add_outer_lower(b_, v);
    }
    b_.diagonal().array() += 1.0;
    b_ = symmetric_from_lower(b_);
    chol_b_ = b_;
    cholesky_in_place(chol_b_, "B = I + V Λ⁻¹ Vᵀ");
    bc_ = chol_b_.triangularView<Eigen::Lower>().solve(h);               // L_B⁻¹h
    w_ = chol_b_.triangularView<Eigen::Lower>().transpose().solve(bc_);  // B⁻¹h = Vα
  }

  VectorXd pa_vector() const {
    return chol_uu_.triangularView<Eigen::Lower>().transpose().solve(w_);
  }

  MatrixXd b_inverse() const {
    MatrixXd inverse = MatrixXd::Identity(m_, m_);
    solve_lower(chol_b_, inverse, false);
    solve_lower(chol_b_, inverse, true);
    return 0.5 * (inverse + inverse.transpose());
  }

  /// Guu = ½L⁻ᵀ(I − B⁻¹ − 2VRVᵀ)L⁻¹ − ½(Pα)(Pα)ᵀ.
  MatrixXd inducing_weight(const MatrixXd& vrv, const VectorXd& pa) const {
    MatrixXd inner = MatrixXd::Identity(m_, m_) - b_inverse() - 2.0 * vrv;
    inner = 0.5 * (inner + inner.transpose());
    solve_lower(chol_uu_, inner, true);
    solve_lower_from_right(chol_uu_, inner);
    return 0.5 * inner - 0.5 * pa * pa.transpose();
  }

  // Σₘᵢ Eₘᵢ ∂/∂θ log Kufₘᵢ for the rows [first, first + e.cols()), E = H ∘ Kuf:
  // ∂/∂ log σg: 2, ∂/∂ log ℓd: (uₘd − xᵢd)²/ℓd², ∂/∂uₘd: −(uₘd − xᵢd)/ℓd².
  void add_cross_kernel_terms(const MatrixXd& e, Index first, Gradient& g) const {
    g.signal += e.sum();
    add_distance_terms(e, x_, first, 1.0, g);
  }

  // tr(Guu dKuu): ∂/∂ log σg: 2(Kuu + jitter), ∂/∂ log ℓd: Kuu ∘ (uₘd − uₙd)²/ℓd²,
  // ∂/∂uₘd: −2 Σₙ Guu,ₘₙ Kuu,ₘₙ (uₘd − uₙd)/ℓd² (both Kuu,ₘₙ and Kuu,ₙₘ move).
  void add_inducing_kernel_terms(const MatrixXd& guu, Gradient& g) const {
    const MatrixXd e = guu.cwiseProduct(kuu_);
    g.signal += e.sum() + kInducingJitter * sf2_ * guu.trace();
    add_distance_terms(e, u_, 0, 2.0, g);
  }

  // For weights e (M × n) on the inducing inputs paired with the points [first, first + n) of
  // `points` (scaled, like u_): Σₘⱼ eₘⱼ (ũₘd − p̃ⱼd)² to ∂/∂ log ℓd and
  // −pull · Σⱼ eₘⱼ (ũₘd − p̃ⱼd)/ℓd to ∂/∂uₘd, as (u − p)/ℓ² = (ũ − p̃)/ℓ.
  void add_distance_terms(const MatrixXd& e, const MatrixXd& points, Index first, double pull,
                          Gradient& g) const {
    Eigen::ArrayXd diff(m_), toward(m_);
    for (Index d = 0; d < u_.cols(); ++d) {
      double spread = 0;
      toward.setZero();
      for (Index j = 0; j < e.cols(); ++j) {
        diff = u_.col(d).array() - points(first + j, d);
        const auto weighted = e.col(j).array() * diff;
        spread += (weighted * diff).sum();
        toward += weighted;
      }
      g.lengthscale[d] += spread;
      g.inducing.col(d) -= (pull / hyper_.lengthscales[d]) * toward.matrix();
    }
  }

  const Eigen::Ref<const VectorXd> y_;
  const SeArdHyperparameters hyper_;
  const bool fitc_;
  const Index n_, m_;
  const double sf2_, sn2_;
  const MatrixXd x_, u_;  // scaled inputs (N × D) and inducing inputs (M × D)
  MatrixXd kuu_;          // Kuu without the jitter
  MatrixXd chol_uu_;      // L
  MatrixXd b_;            // B (both triangles)
  MatrixXd chol_b_;       // L_B
  VectorXd lambda_;       // λ (N)
  VectorXd difference_;   // d = diag(Kff − Qff) (N)
  VectorXd bc_, w_;       // L_B⁻¹h and B⁻¹h
  double weighted_targets_ = 0, log_lambda_sum_ = 0, trace_ = 0;  // yᵀΛ⁻¹y, Σ log λ, Σ d
};

}  // namespace

const char* to_string(SparseApproximation approximation) {
  switch (approximation) {
    case SparseApproximation::vfe:
      return "vfe";
    case SparseApproximation::fitc:
      return "fitc";
  }
  return "unknown";
}

SparseApproximation parse_sparse_approximation(const std::string& name) {
  if (name == "vfe") return SparseApproximation::vfe;
  if (name == "fitc") return SparseApproximation::fitc;
  throw std::invalid_argument("unknown sparse approximation \"" + name +
                              "\" (known: \"vfe\", \"fitc\")");
}

double sparse_log_likelihood(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                             const Eigen::Ref<const VectorXd>& targets,
                             const Eigen::Ref<const RowMatrixX<double>>& inducing,
                             const SeArdHyperparameters& hyper, SparseApproximation approximation,
                             VectorXd* hyper_gradient, RowMatrixX<double>* inducing_gradient) {
  check_shapes(inputs, targets, inducing, hyper);
  const SparseObjective objective(inputs, targets, inducing, hyper, approximation);
  if (hyper_gradient || inducing_gradient) objective.gradient(hyper_gradient, inducing_gradient);
  return objective.value();
}

SparsePosterior sparse_posterior(const Eigen::Ref<const RowMatrixX<double>>& inputs,
                                 const Eigen::Ref<const VectorXd>& targets,
                                 const Eigen::Ref<const RowMatrixX<double>>& inducing,
                                 const SeArdHyperparameters& hyper,
                                 SparseApproximation approximation) {
  check_shapes(inputs, targets, inducing, hyper);
  return SparseObjective(inputs, targets, inducing, hyper, approximation)
      .posterior(inducing, approximation);
}

double SparsePosterior::predict_mean(const Eigen::Ref<const VectorXd>& w) const {
  double mean = 0;
  for (Index m = 0; m < size(); ++m)
    mean += beta[m] * se_ard_kernel(hyperparameters, w, inducing.row(m));
  return mean;
}

double SparsePosterior::predict_variance(const Eigen::Ref<const VectorXd>& w, Noise noise) const {
  VectorXd k(size());
  for (Index m = 0; m < size(); ++m) k[m] = se_ard_kernel(hyperparameters, w, inducing.row(m));
  chol_inducing.triangularView<Eigen::Lower>().solveInPlace(k);  // L_uu⁻¹k
  const double prior_explained = k.squaredNorm();
  chol_b.triangularView<Eigen::Lower>().solveInPlace(k);  // L_B⁻¹L_uu⁻¹k
  double variance =
      std::max(0.0, hyperparameters.signal_variance() - prior_explained + k.squaredNorm());
  if (noise == Noise::include) variance += hyperparameters.noise_variance();
  return variance;
}

InducingPosterior inducing_posterior(const SparsePosterior& posterior) {
  const auto l = posterior.chol_inducing.triangularView<Eigen::Lower>();
  InducingPosterior out;
  out.mean = l * (l.transpose() * posterior.beta);
  // S = L_uu B⁻¹ L_uuᵀ = AᵀA with A = L_B⁻¹L_uuᵀ: A = QR gives S = RᵀR, so L_S = Rᵀ with the
  // signs of R's rows made those of its diagonal (a factor with a diagonal ≥ 0).
  MatrixXd a = posterior.chol_b.triangularView<Eigen::Lower>().solve(
      MatrixXd(posterior.chol_inducing.transpose()));
  const Eigen::HouseholderQR<MatrixXd> qr(a);
  MatrixXd r = qr.matrixQR().triangularView<Eigen::Upper>();
  for (Index k = 0; k < r.rows(); ++k)
    if (r(k, k) < 0) r.row(k) *= -1;
  out.cov_cholesky = r.transpose();
  return out;
}

GpOutput to_gp_output(const SparsePosterior& posterior, const OutputScaling& scaling) {
  return GpOutput(posterior.hyperparameters, posterior.inducing, inducing_posterior(posterior),
                  scaling);
}

}  // namespace gpmpc

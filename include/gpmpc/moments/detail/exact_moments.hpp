/// \file
/// Exact moment matching for the SE kernel at Σw ≠ 0, eq. (10a)–(10h): the per-output terms
/// (10a,d,e), the geometry of each output pair and the dispatch of (10f,g) to the flat
/// (small-D, double) or the panel reduction — fused SIMD tiles for double on an AVX2 or AVX-512
/// SimdPath, GEMM panels otherwise (MomentEvaluatorTpl).
#pragma once

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/detail/cholesky.hpp"
#include "gpmpc/moments/detail/flat_pair_reduction.hpp"
#include "gpmpc/moments/detail/pair_chunks.hpp"
#include "gpmpc/moments/detail/panel_kernels.hpp"
#include "gpmpc/moments/detail/panel_pair_reduction.hpp"
#include "gpmpc/moments/detail/scalar_ops.hpp"
#include "gpmpc/moments/moments.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/moments/vector_exp.hpp"
#include "gpmpc/parallel/lane_plan.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc::detail {

/// The exact moments of z = g(w), w ~ N(μw, Σw), Σw ≠ 0, before the clean-up of Σz (symmetry,
/// PSD, noise) that MomentEvaluatorTpl applies to every method. The constructor precomputes
/// what does not depend on (μw, Σw) — Λi⁻¹, log det Λi, the transposed dictionaries and
/// Wi = Ki⁻¹ − βiβiᵀ of eq. (10b) — into storage sized for the model's capacities, and sizes
/// every workspace; evaluate() does not allocate for Scalar = double. refresh() recomputes the
/// precomputed terms after the model was rewritten in place, without allocation while its
/// dictionaries stay within the capacities seen at construction. For double the kernels run at
/// a SimdPath, the widest the CPU supports unless set_path() chose another; for double the pair
/// reductions (on the baseline path with D ≤ small_dim_max: the flat layout instead) are cut
/// into the fixed chunks of PairChunks, which a ThreadPool (set_thread_pool()) shares out
/// without changing a bit of the result.
template <typename Scalar>
class ExactMomentsTpl {
 public:
  using Vector = VectorX<Scalar>;
  using Matrix = MatrixX<Scalar>;
  using Result = MomentsTpl<Scalar>;

  /// Keeps a reference to `model` (it must outlive this object).
  explicit ExactMomentsTpl(const GpModelTpl<Scalar>& model)
      : model_(&model),
        dim_(model.input_dim()),
        capacity_(model.max_capacity()),
        panels_(capacity_),
        center_(Vector::Zero(model.input_dim())),
        output_(dim_, capacity_),
        pair_(dim_, capacity_) {
    const Index nz = model.output_dim();
    evaluations_.reserve(static_cast<std::size_t>(nz));
    for (Index i = 0; i < nz; ++i) {
      outputs_.push_back(sized_output_terms(model.output(i)));
      evaluations_.emplace_back(dim_, model.output(i).capacity());
    }
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j) pairs_.push_back(sized_pair_terms(i, j));
    if constexpr (std::is_same_v<Scalar, double>) {
      size_chunks();
      make_workspaces(1);
    }
    refresh_terms();
    if constexpr (std::is_same_v<Scalar, double>) {
      if (dim_ <= small_dim_max) flat_.emplace(model, variance_weights());
    }
  }

  /// Recomputes every precomputed term from the model (rewritten in place: GpModelTpl's
  /// revision). Does not allocate while each output's dictionary fits the capacity it had at
  /// construction (a larger one re-sizes that output's storage).
  void refresh() {
    if (model_->max_capacity() > capacity_) {
      capacity_ = model_->max_capacity();
      panels_ = PanelPairReductionTpl<Scalar>(capacity_);
      output_ = OutputWorkspace(dim_, capacity_);
      pair_ = PairWorkspace(dim_, capacity_);
    }
    bool grown = false;
    for (Index i = 0; i < model_->output_dim(); ++i) {
      OutputTerms& t = outputs_[static_cast<std::size_t>(i)];
      if (model_->output(i).size() > t.w.rows()) {
        t = sized_output_terms(model_->output(i));
        evaluations_[static_cast<std::size_t>(i)].size_for(model_->output(i).capacity());
        grown = true;
      }
    }
    if constexpr (std::is_same_v<Scalar, double>) {
      if (grown && chunks_) {
        for (PairTerms& p : pairs_) p = sized_pair_terms(p.i, p.j);
        size_chunks();
        make_workspaces(workspaces_.size());
      }
    }
    refresh_terms();
    if constexpr (std::is_same_v<Scalar, double>) {
      if (flat_) flat_->refresh(*model_, variance_weights());
    }
  }

  /// The kernels' instruction set (double only; AD scalars take the portable path).
  /// \throws std::invalid_argument if this CPU does not support `path`.
  void set_path(SimdPath path) {
    if (!simd_path_supported(path))
      throw std::invalid_argument(std::string("MomentEvaluator: this CPU does not run SimdPath::") +
                                  to_string(path));
    path_ = path;
  }
  /// The kernels' instruction set.
  SimdPath path() const { return path_; }

  /// The threads that share out the per-output terms, the pairs' exponents and the chunks of
  /// the pair reductions (double, except the flat layout; elsewhere the pool is kept but not
  /// used), or none (nullptr): the caller alone. Sizes a workspace per thread.
  void set_thread_pool(std::shared_ptr<ThreadPool> pool) {
    if constexpr (std::is_same_v<Scalar, double>) {
      if (chunks_) {
        const int threads = pool ? pool->thread_count() : 1;
        make_workspaces(static_cast<std::size_t>(threads));
        deal_to_threads(threads);
        Eigen::initParallel();  // Eigen's cache-size constants, before two threads read them
      }
    }
    pool_ = std::move(pool);
  }
  /// The pool of set_thread_pool(), or nullptr.
  const std::shared_ptr<ThreadPool>& thread_pool() const { return pool_; }

  /// μz, Σz, Σwz and G of (10) at (mean, input_cov), input_cov = Σw symmetric and nonzero,
  /// into `out` (sized D × nz). Σz is symmetric up to rounding only.
  /// \returns success; inaccurate if the rounding bound of docs/method.md §3 exceeds
  ///          kMomentAccuracyTolerance of Σz's scale (the result is complete); or
  ///          covariance_not_psd if Σw + Λi or M = Λij^{1/2}ΣwΛij^{1/2} + I is not positive
  ///          definite.
  MomentStatus evaluate(const Eigen::Ref<const Vector>& mean, const Matrix& input_cov,
                        Result& out) {
    for (Index i = 0; i < model_->output_dim(); ++i)
      if (!input_geometry(i, input_cov)) return MomentStatus::covariance_not_psd;
    if constexpr (std::is_same_v<Scalar, double>) {
      if (flat()) flat_->center(mean);
    }
    for (Index i = 0; i < model_->output_dim(); ++i) center(i, mean);
    if constexpr (std::is_same_v<Scalar, double>) {
      if (chunked()) {
        center_ = mean;
        ++evaluation_;
        const MomentStatus status = evaluate_in_chunks(input_cov, out);
        if (status != MomentStatus::success) return status;
      }
    }
    if (!chunked())
      for (Index i = 0; i < model_->output_dim(); ++i)
        if (!output_moments(i, centred(i, 0), input_cov, out, output_))
          return MomentStatus::covariance_not_psd;
    for (std::size_t k = 0; k < pairs_.size(); ++k) {
      const PairTerms& p = pairs_[k];
      Scalar s(0);
      if (chunked())
        s = pair_sums_[Index(k)];
      else if (!pair_reduction(Index(k), p, input_cov, s))
        return MomentStatus::covariance_not_psd;
      const Index i = p.i, j = p.j;
      if (i == j) {  // (10b): σg² − qᵀK⁻¹q − sum(Cii ∘ Wi), with s = sum(Cii ∘ Wi)
        Scalar v = evaluation(i).expected_variance;
        v -= s;
        out.cov(i, i) = v;
      } else {  // (10c): βiᵀ Cij βj = s
        out.cov(i, j) = s;
        out.cov(j, i) = s;
      }
    }
    const bool resolved = rounding_resolved(out);
    map_scaled_outputs(out);
    return resolved ? MomentStatus::success : MomentStatus::inaccurate;
  }

 private:
  using Panels = PanelPairReductionTpl<Scalar>;
  using PanelBuffers = typename Panels::Buffers;

  // What (10) needs of output i that does not depend on (μw, Σw), and its centred dictionary.
  struct OutputTerms {
    Vector lambda;         // Λi = diag(ℓi²)
    Vector inv_lambda;     // Λi⁻¹
    Vector inv_ell;        // Λi^{-1/2}
    double condition = 0;  // an upper bound of cond₂(Ki): (σv² + Nσg²)·‖Ki⁻¹‖₁
    Scalar signal_variance;
    Scalar log_signal_variance;
    Scalar prior_mean;    // mi
    Scalar output_scale;  // si
    bool scaled = false;  // (mi, si) ≠ (0, 1): the moments of gi are mapped onto zi
    Index size = 0;       // N; the matrices below have room for the output's capacity
    Matrix inputs_t;      // D × N dictionary, one point per column (contiguous for GEMM)
    Matrix w;             // Wi = Ki⁻¹ − βiβiᵀ, N × N in the leading block
    Matrix zeta_t;        // ζτ = xτ − μw, D × N, set by center() off the SIMD paths
    // For double: the dictionary and ζ in SIMD rows (padded_rows(capacity) rows, zero-padded).
    MatrixXd inputs_rows;  // xτ, padded N × D
    MatrixXd zeta_rows;    // ζτ, padded N × D, set by center() on a SIMD path
  };
  // What one evaluation computed of output i before the pairs read it: the geometry of Σw at
  // Λi (by input_geometry(), first), then qi and its terms (by output_moments()).
  struct OutputEvaluation {
    // Built in place (evaluations_ is reserved): a copied Eigen::LLT that never factorised
    // would copy its uninitialised status.
    OutputEvaluation(Index dim, Index capacity)
        : m_llt(dim), scaled_cov(Matrix::Zero(dim, dim)), shrink(Matrix::Zero(dim, dim)) {
      size_for(capacity);
    }
    // Storage for a dictionary of up to `capacity` points (zero-padded).
    void size_for(Index capacity) {
      q.setZero(padded_rows(capacity));
      beta_q.setZero(padded_rows(capacity));
      whitened_q.setZero(capacity);
    }
    CholeskyTpl<Scalar> m_llt;  // of Mi = Λi^{-1/2}ΣwΛi^{-1/2} + I
    Matrix scaled_cov;          // Λi^{-1/2}ΣwΛi^{-1/2}, then Mi⁻¹ of it
    Matrix shrink;  // Pi = Λi⁻¹ − (Σw + Λi)⁻¹ = Λi⁻¹Σw(Σw + Λi)⁻¹, O(Σw)
    Scalar half_log_det{0};       // ½ log det Mi = ½ log det(ΣwΛi⁻¹ + I)
    Vector q;                     // qτ of (10a), zero-padded to padded_rows(capacity)
    Vector beta_q;                // βτ qτ, zero-padded
    Vector whitened_q;            // L⁻¹q, L the Cholesky factor of Ki
    Scalar expected_variance{0};  // σg² − qᵀKi⁻¹q
    double spread = 0;            // ρ = Tr(ΣwΛi⁻¹), which bounds |r| of (10f) − (10a)
    double mean_mass = 0;         // Σ|βτ qτ|, the scale of the rounding of μz,i
  };
  // What (10f,g) needs of the pair (i, j ≥ i) that does not depend on (μw, Σw).
  struct PairTerms {
    Index i = 0, j = 0;  // i ≤ j
    Vector d;            // Λij^{1/2} = (Λi⁻¹ + Λj⁻¹)^{1/2}
    Vector s_i, s_j;     // Λi⁻¹Λij^{-1/2}, Λj⁻¹Λij^{-1/2}
    // For double with D > small_dim_max, set by prepare_pair(): the exponent of (10f),
    // row(τ) + col(τ') + ζτᵀ Hij ζτ', that every chunk of the pair reads.
    VectorXd row, col;    // row(τ) with log c, padded Ni; col(τ'), padded Nj
    MatrixXd cross_rows;  // SIMD paths: (Hij ζj)ᵀ in SIMD rows, padded Nj × D
    MatrixXd cross;       // baseline: Hij ζj, D × Nj
  };
  // Workspace of output_moments().
  struct OutputWorkspace {
    OutputWorkspace(Index dim, Index n_max)
        : cov_plus_lambda(Matrix::Zero(dim, dim)),
          cov_plus_lambda_llt(dim),
          whitened_zeta(Matrix::Zero(dim, n_max)),
          whitened_block(Vector::Zero(simd_row_padding * dim)),
          inverse_diagonal(Vector::Zero(dim)),
          beta_q(Vector::Zero(padded_rows(n_max))),
          gain(Vector::Zero(dim)) {}
    Matrix cov_plus_lambda;                   // Σw + Λi
    CholeskyTpl<Scalar> cov_plus_lambda_llt;  // its Cholesky factor L
    Matrix whitened_zeta;                     // L⁻¹ζ, D × max N (baseline path)
    Vector whitened_block;                    // L⁻¹ζ of one SIMD block of rows (SIMD paths)
    Vector inverse_diagonal;                  // 1 / L(d, d) (SIMD paths)
    Vector beta_q;                            // βτ qτ of (10a), padded max N
    Vector gain;                              // (Σw + Λi)⁻¹ Σ_τ βτ qτ ζτ, D
  };
  // Workspace of pair_forms() and what follows it.
  struct PairWorkspace {
    PairWorkspace(Index dim, Index n_max)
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
    Matrix scaled_cov;          // DΣwD, D = Λij^{1/2}
    Matrix m;                   // M = DΣwD + I
    CholeskyTpl<Scalar> m_llt;  // its Cholesky factor
    Matrix g;                   // G = M⁻¹(DΣwD), symmetrised
    Matrix self_form;           // Hii − Λi⁻¹ (or Hjj − Λj⁻¹)
    Matrix cross_form;          // Hij = Λi⁻¹ Rij⁻¹Σw Λj⁻¹
    Matrix other_self_form;     // Hjj − Λj⁻¹, for the SIMD paths
    Matrix self_form_zeta;      // (Hii − Λi⁻¹)ζ, D × max N
    Matrix cross_zeta;          // Hij ζj, D × max N
    Vector row, col;            // the exponent's terms in τ and in τ', max N
  };
  // ζ of one output as a worker thread centres it for itself (centred()).
  struct CentredCopy {
    CentredCopy(Index dim, Index n_max)
        : cols(Matrix::Zero(dim, n_max)), rows(MatrixXd::Zero(padded_rows(n_max), dim)) {}
    Matrix cols;                   // ζ, D × max N
    MatrixXd rows;                 // ζ in SIMD rows, padded max N × D (SIMD paths)
    std::uint64_t evaluation = 0;  // the evaluation it was centred for (0: none)
  };
  // The workspace of one thread of evaluate_in_chunks(), on cache lines of its own.
  struct alignas(64) ThreadWorkspace {
    ThreadWorkspace(Index dim, Index n_max, Index outputs)
        : output(dim, n_max), pair(dim, n_max), panels(n_max), inputs(outputs, {dim, n_max}) {}
    OutputWorkspace output;
    PairWorkspace pair;
    PanelBuffers panels;
    std::vector<CentredCopy> inputs;  // per output; thread 0 reads the outputs' own instead
  };
  // ζ of one output as one thread reads it: in SIMD rows on a SIMD path (the only layout
  // centred there), in columns otherwise.
  struct CentredInputs {
    typename Matrix::ConstColsBlockXpr cols;  // D × N, baseline and AD
    SimdRows rows;                            // SIMD paths
  };

  const OutputTerms& output(Index i) const { return outputs_[static_cast<std::size_t>(i)]; }
  const OutputEvaluation& evaluation(Index i) const {
    return evaluations_[static_cast<std::size_t>(i)];
  }
  OutputEvaluation& evaluation(Index i) { return evaluations_[static_cast<std::size_t>(i)]; }
  // The dictionary part of output t's terms: ζ (D × N) and Wi (N × N).
  static auto zeta(const OutputTerms& t) { return t.zeta_t.leftCols(t.size); }
  static auto variance_weight(const OutputTerms& t) { return t.w.topLeftCorner(t.size, t.size); }
  // Wi of output i, for the flat reduction.
  auto variance_weights() const {
    return [this](Index i) { return variance_weight(output(i)); };
  }

  // Storage of output o's terms, for its capacity.
  OutputTerms sized_output_terms(const GpOutputTpl<Scalar>& o) const {
    OutputTerms t;
    t.lambda = Vector::Zero(dim_);
    t.inv_lambda = Vector::Zero(dim_);
    t.inputs_t = Matrix::Zero(dim_, o.capacity());
    t.w = Matrix::Zero(o.capacity(), o.capacity());
    t.zeta_t = Matrix::Zero(dim_, o.capacity());
    if constexpr (std::is_same_v<Scalar, double>) {
      t.inputs_rows = MatrixXd::Zero(padded_rows(o.capacity()), dim_);
      t.zeta_rows = MatrixXd::Zero(padded_rows(o.capacity()), dim_);
    }
    return t;
  }
  PairTerms sized_pair_terms(Index i, Index j) const {
    PairTerms p;
    p.i = i;
    p.j = j;
    p.d = Vector::Zero(dim_);
    p.s_i = Vector::Zero(dim_);
    p.s_j = Vector::Zero(dim_);
    if constexpr (std::is_same_v<Scalar, double>) {
      const Index ni = model_->output(i).capacity(), nj = model_->output(j).capacity();
      p.row = VectorXd::Zero(padded_rows(ni));
      p.col = VectorXd::Zero(padded_rows(nj));
      p.cross_rows = MatrixXd::Zero(padded_rows(nj), dim_);
      p.cross = MatrixXd::Zero(dim_, nj);
    }
    return p;
  }

  // `count` thread workspaces for the current capacity, built in place: a copied Eigen::LLT
  // that never factorised would copy its uninitialised status.
  void make_workspaces(std::size_t count) {
    workspaces_.clear();
    workspaces_.reserve(count);
    for (std::size_t k = 0; k < count; ++k)
      workspaces_.emplace_back(dim_, capacity_, k == 0 ? 0 : model_->output_dim());
  }

  // The chunks of every pair, for the outputs' capacities (double).
  void size_chunks() {
    const auto pairs = static_cast<Index>(pairs_.size());
    chunks_.emplace(pairs, [this](Index k) {
      return model_->output(pairs_[static_cast<std::size_t>(k)].j).capacity();
    });
    pair_sums_ = VectorXd::Zero(pairs);
    const auto tasks = static_cast<std::size_t>(model_->output_dim() + pairs);
    setup_order_.assign(tasks, 0);
    set_up_ok_.resize(tasks);
    deal_to_threads(std::max<int>(1, static_cast<int>(workspaces_.size())));
  }

  // Plans for `threads` threads: the chunks, then the steps before them. Allocates.
  void deal_to_threads(int threads) {
    chunks_->set_threads(threads);
    setup_plan_ = LanePlan(threads, static_cast<Index>(setup_order_.size()));
    deal_setup_steps();
  }

  // The steps before the chunks (the outputs' and the pairs') dealt to the threads: each pair's
  // step to the thread that reduces its first chunks (PairChunks::owner), where the exponent's
  // terms it writes are read next; then the outputs, each to the thread with the least work.
  // Largest first, by their cost in dictionary rows of depth D², an output's row (its whitening
  // and exponential) weighted 3.5 times a pair's.
  void deal_setup_steps() {
    const auto nz = static_cast<Index>(outputs_.size());
    auto cost = [&](Index task) {
      if (task < nz) return 3.5 * double(output(task).size);
      const PairTerms& p = pairs_[static_cast<std::size_t>(task - nz)];
      const Index ni = output(p.i).size, nj = output(p.j).size;
      if (ni == 0 || nj == 0) return 0.0;
      return double(p.i == p.j ? 2 * ni : ni + 2 * nj);
    };
    for (std::size_t k = 0; k < setup_order_.size(); ++k) setup_order_[k] = Index(k);
    std::sort(setup_order_.begin(), setup_order_.end(), [&](Index a, Index b) {
      const bool pa = a >= nz, pb = b >= nz;  // pairs first
      const double ca = cost(a), cb = cost(b);
      return pa != pb ? pa : ca != cb ? ca > cb : a < b;
    });
    setup_plan_.clear();
    for (const Index task : setup_order_) {
      const int thread = task < nz ? setup_plan_.least_loaded() : chunks_->owner(task - nz);
      setup_plan_.add(thread, task, cost(task));
    }
  }

  void refresh_terms() {
    for (Index i = 0; i < model_->output_dim(); ++i)
      refresh_output_terms(model_->output(i), outputs_[static_cast<std::size_t>(i)]);
    for (PairTerms& p : pairs_) refresh_pair_terms(p);
    if constexpr (std::is_same_v<Scalar, double>) {
      if (chunks_) {
        chunks_->rebuild(static_cast<Index>(pairs_.size()), [this](Index k) {
          const PairTerms& p = pairs_[static_cast<std::size_t>(k)];
          return PairChunks::PairShape{output(p.i).size, output(p.j).size, p.i == p.j};
        });
        deal_setup_steps();
      }
    }
  }

  void refresh_output_terms(const GpOutputTpl<Scalar>& o, OutputTerms& t) const {
    using std::log;
    const auto& ell = o.hyperparameters().lengthscales;
    t.lambda = ell.cwiseProduct(ell);
    t.inv_lambda = t.lambda.cwiseInverse();
    t.inv_ell = ell.cwiseInverse();
    t.signal_variance = o.hyperparameters().signal_variance();
    t.log_signal_variance = log(t.signal_variance);
    t.prior_mean = o.prior_mean();
    t.output_scale = o.output_scale();
    t.scaled = !(value_of(t.prior_mean) == 0 && value_of(t.output_scale) == 1);
    const Index n = o.size();
    t.size = n;
    t.inputs_t.leftCols(n) = o.inputs().transpose();
    if constexpr (std::is_same_v<Scalar, double>) {
      t.inputs_rows.setZero();
      t.inputs_rows.topRows(n) = o.inputs();
    }
    // (10b)'s Tr(K⁻¹C) − βᵀCβ as one reduction, sum(C ∘ (K⁻¹ − ββᵀ)), for symmetric C.
    const auto inverse = o.gram_inverse();
    const auto beta = o.beta();
    double inverse_norm = 0;  // ‖K⁻¹‖₁, the largest column sum
    for (Index c = 0; c < n; ++c) {
      double column = 0;
      for (Index r = 0; r < n; ++r) {
        t.w(r, c) = inverse(r, c) - beta[r] * beta[c];
        column += std::abs(value_of(inverse(r, c)));
      }
      inverse_norm = std::max(inverse_norm, column);
    }
    // λmax(K) ≤ σv² + Nσg² (Gershgorin), ‖K⁻¹‖₂ ≤ ‖K⁻¹‖₁ for symmetric K.
    t.condition =
        (value_of(o.hyperparameters().noise_variance()) + double(n) * value_of(t.signal_variance)) *
        inverse_norm;
  }

  // The rounding bound of every entry of Σz beyond the point posterior's (docs/method.md §3),
  // in the units of g: that of Σz,ii into out.variance_error_bound; whether each is within
  // kMomentAccuracyTolerance of its scale, Σz,ii for a variance, √(Σz,ii Σz,jj) for a
  // covariance.
  bool rounding_resolved(Result& out) const {
    constexpr double eps = std::numeric_limits<double>::epsilon();
    const Index nz = model_->output_dim();
    const double d = double(dim_);
    auto variance = [&](Index i) { return std::max(value_of(out.cov(i, i)), 0.0); };
    bool resolved = true;
    for (Index i = 0; i < nz; ++i) {
      const OutputTerms& t = output(i);
      const OutputEvaluation& e = evaluation(i);
      const double sg2 = value_of(t.signal_variance), mu = value_of(out.mean[i]);
      const double bound = eps * (8 * d * (sg2 + mu * mu) + t.condition * sg2 * e.spread);
      out.variance_error_bound[i] = bound;
      resolved &= bound <= kMomentAccuracyTolerance * variance(i);
    }
    for (Index i = 0; i < nz; ++i)
      for (Index j = i + 1; j < nz; ++j) {
        const OutputEvaluation& a = evaluation(i);
        const OutputEvaluation& b = evaluation(j);
        const double mu = std::abs(value_of(out.mean[i]) * value_of(out.mean[j]));
        const double bound =
            eps * (8 * d * mu + a.mean_mass * b.mean_mass * std::max(a.spread, b.spread));
        resolved &= bound <= kMomentAccuracyTolerance * std::sqrt(variance(i) * variance(j));
      }
    return resolved;
  }

  void refresh_pair_terms(PairTerms& p) const {
    using std::log;
    using std::sqrt;
    const OutputTerms& a = output(p.i);
    const OutputTerms& b = output(p.j);
    for (Index d = 0; d < dim_; ++d) p.d[d] = sqrt(a.inv_lambda[d] + b.inv_lambda[d]);
    p.s_i = a.inv_lambda.cwiseQuotient(p.d);
    p.s_j = b.inv_lambda.cwiseQuotient(p.d);
  }

  // ζ = x − μw of output i into zeta_rows on a SIMD path, into zeta_t otherwise.
  void center(Index i, const Eigen::Ref<const Vector>& mean) {
    OutputTerms& t = outputs_[static_cast<std::size_t>(i)];
    center_into(t, mean, t.zeta_t, t.zeta_rows);
  }
  void center_into(const OutputTerms& t, const Eigen::Ref<const Vector>& mean, Matrix& cols,
                   MatrixXd& rows) const {
    const Index n = t.size;
    if constexpr (std::is_same_v<Scalar, double>) {
      if (simd_pairs()) {
        const Index padded = padded_rows(n);
        rows.topRows(padded) = t.inputs_rows.topRows(padded).rowwise() - mean.transpose();
        return;
      }
    }
    cols.leftCols(n) = t.inputs_t.leftCols(n).colwise() - mean;
  }

  // ζ of output i as `thread` reads it after center(): thread 0 (the caller of evaluate())
  // the output's own, a worker its copy, centred at its first use in each evaluation. A worker
  // that read the caller's ζ would pull it over from the caller's core at every evaluation,
  // and the caller's next centring would have to take it back.
  CentredInputs centred(Index i, int thread) {
    const OutputTerms& t = output(i);
    if (thread == 0) return {zeta(t), simd_rows(t)};
    CentredCopy& c =
        workspaces_[static_cast<std::size_t>(thread)].inputs[static_cast<std::size_t>(i)];
    if (c.evaluation != evaluation_) {
      center_into(t, center_, c.cols, c.rows);
      c.evaluation = evaluation_;
    }
    return {std::as_const(c.cols).leftCols(t.size), {c.rows.data(), c.rows.rows(), t.size}};
  }

  // The geometry of Σw at output i's lengthscales into evaluation(i), before anything reads
  // it: Mi = Λi^{-1/2}ΣwΛi^{-1/2} + I, ½ log det Mi and Pi = Λi^{-1/2}Mi⁻¹(Λi^{-1/2}ΣwΛi^{-1/2})
  // Λi^{-1/2} = Λi⁻¹ − (Σw + Λi)⁻¹, formed without that difference so that it keeps its
  // relative accuracy as Σw → 0 (it enters r of (10f) − (10a), docs/method.md §3). False if
  // Mi is not positive definite.
  bool input_geometry(Index i, const Matrix& input_cov) {
    const OutputTerms& t = output(i);
    OutputEvaluation& e = evaluation(i);
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r)
        e.scaled_cov(r, c) = t.inv_ell[r] * input_cov(r, c) * t.inv_ell[c];
    e.shrink = e.scaled_cov;
    e.shrink.diagonal().array() += Scalar(1);
    if (!e.m_llt.compute(e.shrink)) return false;
    e.half_log_det = e.m_llt.half_log_det();
    e.spread = 0;
    for (Index d = 0; d < dim_; ++d) e.spread += value_of(e.scaled_cov(d, d));
    e.m_llt.solve_in_place(e.scaled_cov);
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r)
        e.shrink(r, c) =
            t.inv_ell[r] * half_sum(e.scaled_cov(r, c), e.scaled_cov(c, r)) * t.inv_ell[c];
    return true;
  }

  // (10a,d,e) for output i with its centred inputs z: μg,i, Σwg[:, i] and Gi into `out`, qi,
  // βi ∘ qi and σg² − qiᵀKi⁻¹qi into evaluation(i), in `ws`. After input_geometry(i). False
  // if Σw + Λi is not positive definite.
  bool output_moments(Index i, const CentredInputs& z, const Matrix& input_cov, Result& out,
                      OutputWorkspace& ws) {
    const OutputTerms& t = output(i);
    OutputEvaluation& e = evaluation(i);
    const Index n = t.size;
    if (n == 0) {  // the prior: E[g] = 0, Cov(w, g) = 0, Var(g) = σg²
      out.mean[i] = Scalar(0);
      out.cross_cov.col(i).setZero();
      out.cross_gain.col(i).setZero();
      e.expected_variance = t.signal_variance;
      e.mean_mass = 0;
      return true;
    }
    // (10a,e) with the Cholesky factor of Σw + Λi (SPD even for singular Σw):
    // det(ΣwΛi⁻¹ + I) = det Mi, ζᵀ(Σw + Λi)⁻¹ζ = ‖L⁻¹ζ‖².
    ws.cov_plus_lambda = input_cov;
    ws.cov_plus_lambda.diagonal() += t.lambda;
    auto& llt = ws.cov_plus_lambda_llt;
    if (!llt.compute(ws.cov_plus_lambda)) return false;
    const Scalar log_c = t.log_signal_variance - e.half_log_det;  // log of σ² det(·)^(−½)
    auto beta_q = ws.beta_q.head(n);
    whitened_half_norms(z, ws);
    if constexpr (std::is_same_v<Scalar, double>)
      exp_shifted_inplace(beta_q.data(), log_c, n, path_);
    else
      beta_q = (beta_q.array() + log_c).exp();
    // qτ, and βτ qτ (the mean's terms) in place, in one pass.
    const auto beta = model_->output(i).beta();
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
    e.expected_variance -=
        lower_solve_squared_norm(model_->output(i).cholesky_lower(), e.whitened_q);
    out.mean[i] = beta_q.sum();
    // (10d): Σwz[:, i] = Σw (Σw + Λi)⁻¹ Σ_τ βτ qτ ζτ.
    weighted_sum(z, beta_q, ws.gain);
    llt.solve_in_place(ws.gain);
    out.cross_gain.col(i) = ws.gain;
    out.cross_cov.col(i).noalias() = input_cov.lazyProduct(ws.gain);
    return true;
  }

  // x ← L⁻¹x for the leading N entries of x, L (N × N) lower triangular and column-major,
  // and returns ‖L⁻¹x‖². Column by column: each step is an axpy down a contiguous column of L
  // (vectorised for double), and a dictionary of 30 points is solved in less than Eigen's
  // blocked triangular solve takes to set up.
  template <typename Lower>
  static Scalar lower_solve_squared_norm(const Lower& l, Vector& x) {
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

  // −½‖L⁻¹ζτ‖² of (10a) for every τ of the centred inputs z into ws.beta_q, L the factor in
  // ws.cov_plus_lambda_llt: a block of SIMD rows at a time on a SIMD path.
  void whitened_half_norms(const CentredInputs& z, OutputWorkspace& ws) const {
    const auto& llt = ws.cov_plus_lambda_llt;
    if constexpr (std::is_same_v<Scalar, double>) {
      if (simd_pairs()) {
        const MatrixXd& l = llt.lower();
        ws.inverse_diagonal = l.diagonal().cwiseInverse();
        whitened_half_norm(path_, z.rows, l.data(), l.outerStride(), ws.inverse_diagonal.data(),
                           dim_, ws.whitened_block.data(), ws.beta_q.data());
        return;
      }
    }
    auto y = ws.whitened_zeta.leftCols(z.cols.cols());
    y = z.cols;
    llt.solve_lower_in_place(y);
    ws.beta_q.head(y.cols()) = Scalar(-0.5) * y.colwise().squaredNorm().transpose();
  }

  // sum = Σ_τ w(τ) ζτ (D) over the centred inputs z, from the layout centred on this path.
  template <typename Weights>
  void weighted_sum(const CentredInputs& z, const Weights& w, Vector& sum) const {
    if constexpr (std::is_same_v<Scalar, double>) {
      if (simd_pairs()) {
        const Eigen::Map<const MatrixXd, 0, Eigen::OuterStride<>> rows(
            z.rows.data, z.rows.size, dim_, Eigen::OuterStride<>(z.rows.stride));
        sum.noalias() = rows.transpose() * w;
        return;
      }
    }
    sum.noalias() = z.cols * w;
  }

  // Hij of the pair p into ws.cross_form, G into ws.g and log c of (10f) into log_c. False if
  // M is not positive definite.
  bool pair_forms(const PairTerms& p, const Matrix& input_cov, PairWorkspace& ws,
                  Scalar& log_c) const {
    // Symmetric forms with D = Λij^{1/2}, M = DΣwD + I (SPD): det Rij = det M and
    // Rij⁻¹Σw = D⁻¹GD⁻¹ with G = I − M⁻¹ = M⁻¹(DΣwD), so no inverse of Σw is needed. After
    // input_geometry() of both outputs.
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) ws.scaled_cov(r, c) = p.d[r] * input_cov(r, c) * p.d[c];
    ws.m = ws.scaled_cov;
    ws.m.diagonal().array() += Scalar(1);
    if (!ws.m_llt.compute(ws.m)) return false;
    const Scalar half_log_det_m = ws.m_llt.half_log_det();
    ws.g = ws.scaled_cov;
    ws.m_llt.solve_in_place(ws.g);  // symmetric up to rounding
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < c; ++r) ws.g(r, c) = ws.g(c, r) = half_sum(ws.g(r, c), ws.g(c, r));

    // r = log Qij(τ, τ') − log qiτ − log qjτ' = row(τ) + col(τ') + ζτᵀ Hij ζτ', with ξ of
    // (10h) expanded and (10a) taken off: Hij = Λi⁻¹ Rij⁻¹Σw Λj⁻¹,
    // row(τ) = c0 + ½ζτᵀ(Hii − Pi)ζτ, col(τ') = ½ζτ'ᵀ(Hjj − Pj)ζτ', c0 = ½log(det Mi det Mj /
    // det M); every term is O(Σw), so e^r − 1 keeps its digits where Qij ≈ qiqjᵀ.
    log_c = evaluation(p.i).half_log_det;
    log_c += evaluation(p.j).half_log_det;
    log_c -= half_log_det_m;
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) ws.cross_form(r, c) = p.s_i[r] * ws.g(r, c) * p.s_j[c];
    return true;
  }

  // (10f,g) for one output pair in one piece (AD scalars, and double with D ≤ small_dim_max),
  // into `result`: sum(Cii ∘ Wi) for i = j, βiᵀCijβj otherwise, Cij = Qij − qiqjᵀ. After
  // output_moments() of both outputs. False if M is not positive definite.
  bool pair_reduction(Index pair, const PairTerms& p, const Matrix& input_cov, Scalar& result) {
    const OutputTerms& a = output(p.i);
    const OutputTerms& b = output(p.j);
    PairWorkspace& ws = pair_;
    const Index ni = a.size, nj = b.size;
    result = Scalar(0);
    if (ni == 0 || nj == 0) return true;  // Qij has no entry
    Scalar log_c;
    if (!pair_forms(p, input_cov, ws, log_c)) return false;
    half_quadratic_form(p.s_i, p.i, zeta(a), ws, ws.row.head(ni));
    if (p.i == p.j)
      ws.col.head(ni) = ws.row.head(ni);
    else
      half_quadratic_form(p.s_j, p.j, zeta(b), ws, ws.col.head(nj));
    ws.row.head(ni) = ws.row.head(ni).array() + log_c;
    auto hz = ws.cross_zeta.leftCols(nj);
    multiply_into(hz, ws.cross_form, zeta(b));

    const OutputEvaluation& ea = evaluation(p.i);
    const OutputEvaluation& eb = evaluation(p.j);
    if constexpr (std::is_same_v<Scalar, double>) {
      if (flat()) {
        result = flat_->reduce(pair, p.i, p.j, hz, ws.row, ws.col, ea.q.data(), eb.q.data());
        return true;
      }
    }
    if (p.i == p.j)
      result = panels_.same_output(path_, zeta(a), hz, ws.row, ws.col, variance_weight(a),
                                   ea.q.head(ni));
    else
      result = panels_.cross_output(path_, zeta(a), hz, ws.row, ws.col, ea.beta_q.head(ni),
                                    eb.beta_q.head(nj));
    return true;
  }

  // Whether the pairs are reduced in the flat layout of flat_: double on the baseline path with
  // D ≤ small_dim_max, where the GEMM panels' set-up for depth-D products would cost more than
  // the products (on a SIMD path the tiles have no set-up and win at every size).
  bool flat() const { return flat_.has_value() && path_ == SimdPath::baseline; }
  // Whether the pairs are reduced in the chunks of chunks_: double, unless flat().
  bool chunked() const {
    if constexpr (std::is_same_v<Scalar, double>)
      return chunks_.has_value() && !flat();
    else
      return false;
  }
  // Whether (10f,g) take the fused SIMD tiles: double on a SIMD path.
  bool simd_pairs() const { return chunked() && path_ != SimdPath::baseline; }

  // (10a,d,e) of every output and (10f,g) of every pair into pair_sums_ after center(): first
  // the outputs' terms and the pairs' exponents, then the chunks of the pairs, each step on
  // the pool if there is one and the pairs are large enough, its items as the plans dealt them.
  MomentStatus evaluate_in_chunks(const Matrix& input_cov, Result& out) {
    ThreadPool* pool = chunks_->worth_sharing() ? pool_.get() : nullptr;
    const auto nz = static_cast<Index>(outputs_.size());
    auto set_up = [&](Index item, int thread) {
      const Index task = setup_plan_.item(item);
      if (task < 0) return;
      ThreadWorkspace& ws = workspaces_[static_cast<std::size_t>(thread)];
      const bool ok = task < nz
                          ? output_moments(task, centred(task, thread), input_cov, out, ws.output)
                          : prepare_pair(pairs_[static_cast<std::size_t>(task - nz)], input_cov,
                                         thread, ws.pair);
      set_up_ok_[static_cast<std::size_t>(task)].value = ok;
    };
    if (!share(pool, setup_plan_.call_size(), set_up)) return MomentStatus::numerical_failure;
    for (const CacheLineSlot<bool>& ok : set_up_ok_)
      if (!ok.value) return MomentStatus::covariance_not_psd;
    auto reduce_chunk = [this](Index pair, Index c_begin, Index c_end, int thread) {
      return chunk_sum(pairs_[static_cast<std::size_t>(pair)], c_begin, c_end, thread);
    };
    auto run = [&](Index count, const auto& task) { return share(pool, count, task); };
    if (!chunks_->reduce(run, reduce_chunk, pair_sums_)) return MomentStatus::numerical_failure;
    return MomentStatus::success;
  }

  // task(item, thread) for every item in [0, count), on `pool` or (nullptr) on this thread.
  template <typename Task>
  static bool share(ThreadPool* pool, Index count, const Task& task) {
    if (pool != nullptr) return pool->for_each(count, task);
    for (Index item = 0; item < count; ++item) task(item, 0);
    return true;
  }

  // The exponent of (10f) for the pair p into p.row, p.col and p.cross (or p.cross_rows on a
  // SIMD path), on `thread` in `ws`. False if M is not positive definite.
  bool prepare_pair(PairTerms& p, const Matrix& input_cov, int thread, PairWorkspace& ws) {
    const OutputTerms& a = output(p.i);
    const OutputTerms& b = output(p.j);
    const Index ni = a.size, nj = b.size;
    if (ni == 0 || nj == 0) return true;  // Qij has no entry
    double log_c;
    if (!pair_forms(p, input_cov, ws, log_c)) return false;
    const CentredInputs za = centred(p.i, thread), zb = centred(p.j, thread);
    if (!simd_pairs()) {
      half_quadratic_form(p.s_i, p.i, za.cols, ws, p.row.head(ni));
      if (p.i == p.j)
        p.col.head(ni) = p.row.head(ni);
      else
        half_quadratic_form(p.s_j, p.j, zb.cols, ws, p.col.head(nj));
      p.row.head(ni).array() += log_c;
      auto hz = p.cross.leftCols(nj);
      multiply_into(hz, ws.cross_form, zb.cols);
      return true;
    }
    // With i = j: col(τ) = ½ζτᵀ(Hii − Pi)ζτ and row = col + c0.
    self_form(p.s_i, p.i, ws.g, ws.self_form);
    if (p.i == p.j) {
      const Index padded = padded_rows(ni);
      detail::half_quadratic_form(path_, za.rows, ws.self_form.data(), dim_, 0.0, p.col.data());
      p.row.head(padded) = p.col.head(padded).array() + log_c;
    } else {
      detail::half_quadratic_form(path_, za.rows, ws.self_form.data(), dim_, log_c, p.row.data());
      self_form(p.s_j, p.j, ws.g, ws.other_self_form);
      detail::half_quadratic_form(path_, zb.rows, ws.other_self_form.data(), dim_, 0.0,
                                  p.col.data());
    }
    form_times_rows(path_, zb.rows, ws.cross_form.data(), dim_, p.cross_rows.data(),
                    p.cross_rows.rows());
    return true;
  }

  // The part of the pair p's reduction in the columns [c_begin, c_end) of Qij, after
  // prepare_pair(p), on `thread`: reads p, the outputs' terms and the thread's workspace only.
  double chunk_sum(const PairTerms& p, Index c_begin, Index c_end, int thread) {
    const OutputTerms& a = output(p.i);
    const OutputTerms& b = output(p.j);
    const CentredInputs za = centred(p.i, thread), zb = centred(p.j, thread);
    const OutputEvaluation& ea = evaluation(p.i);
    const OutputEvaluation& eb = evaluation(p.j);
    if (simd_pairs()) {
      const PairOperands operands{za.rows,
                                  zb.rows,
                                  p.row.data(),
                                  p.col.data(),
                                  {p.cross_rows.data(), p.cross_rows.rows(), b.size},
                                  dim_};
      if (p.i == p.j)
        return same_output_sum(path_, operands, a.w.data(), a.w.outerStride(), ea.q.data(), c_begin,
                               c_end);
      return cross_output_sum(path_, operands, ea.beta_q.data(), eb.beta_q.data(), c_begin, c_end);
    }
    PanelBuffers& buffers = workspaces_[static_cast<std::size_t>(thread)].panels;
    if (p.i == p.j)
      return Panels::same_output_columns(path_, za.cols, p.cross.leftCols(a.size), p.row, p.col,
                                         variance_weight(a), ea.q.head(a.size), c_begin, c_end,
                                         buffers);
    return Panels::cross_output_columns(path_, za.cols, p.cross.leftCols(b.size), p.row, p.col,
                                        ea.beta_q.head(a.size), eb.beta_q.head(b.size), c_begin,
                                        c_end, buffers);
  }

  static SimdRows simd_rows(const OutputTerms& t) {
    return {t.zeta_rows.data(), t.zeta_rows.rows(), t.size};
  }

  // S G S − Pi for output i, S = diag(s), into `form` (D × D).
  void self_form(const Vector& s, Index i, const Matrix& g, Matrix& form) const {
    for (Index c = 0; c < dim_; ++c)
      for (Index r = 0; r < dim_; ++r) form(r, c) = s[r] * g(r, c) * s[c];
    form -= evaluation(i).shrink;
  }

  // ½ζτᵀ(S G S − Pi)ζτ for every τ of output i, S = diag(s), into `term` (size N).
  template <typename Zeta>
  void half_quadratic_form(const Vector& s, Index i, const Zeta& z, PairWorkspace& ws,
                           Eigen::Ref<Vector> term) const {
    const Index n = output(i).size;
    self_form(s, i, ws.g, ws.self_form);
    auto pz = ws.self_form_zeta.leftCols(n);
    multiply_into(pz, ws.self_form, z);
    if (dim_ <= small_dim_max) {  // a column-wise reduction of D ≤ 4 rows: plain loops
      for (Index k = 0; k < n; ++k) {
        Scalar sum = z(0, k) * pz(0, k);
        for (Index d = 1; d < dim_; ++d) sum += z(d, k) * pz(d, k);
        term[k] = Scalar(0.5) * sum;
      }
    } else {
      term = Scalar(0.5) * (z.array() * pz.array()).colwise().sum().transpose();
    }
  }

  // The moments of z from those of g for the outputs with a prior mean or scale (zi = mi +
  // si·gi, MomentEvaluatorTpl's class comment): row and column i of Σ scaled by si scale Σii
  // by si² and Σij by si sj. In steps on copies, as in half_sum().
  void map_scaled_outputs(Result& out) const {
    const Index nz = model_->output_dim();
    for (Index i = 0; i < nz; ++i) {
      const OutputTerms& t = output(i);
      if (!t.scaled) continue;
      Scalar s = t.output_scale, m = t.prior_mean;
      out.mean[i] *= s;
      out.mean[i] += m;
      for (Index d = 0; d < dim_; ++d) {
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

  const GpModelTpl<Scalar>* model_;
  Index dim_;
  Index capacity_;  // the largest dictionary the workspaces hold
  std::vector<OutputTerms> outputs_;
  std::vector<OutputEvaluation> evaluations_;  // per output, rewritten by every evaluation
  std::vector<PairTerms> pairs_;               // (i, j ≥ i), i = 0..nz−1, j = i..nz−1
  std::optional<FlatPairReduction> flat_;      // D ≤ small_dim_max and Scalar = double only
  Panels panels_;                              // AD scalars
  // Double with D > small_dim_max: the chunks of the pair reductions, their pair sums, the
  // threads that share them out and a panel workspace per thread (for the baseline path).
  std::optional<PairChunks> chunks_;
  VectorXd pair_sums_;
  std::vector<Index> setup_order_;  // scratch of deal_setup_steps()
  LanePlan setup_plan_;             // outputs 0..nz−1 and pairs nz + k, dealt to the threads
  std::vector<CacheLineSlot<bool>> set_up_ok_;  // by output, then pair: its step succeeded
  std::shared_ptr<ThreadPool> pool_;
  std::vector<ThreadWorkspace> workspaces_;  // one per thread of the pool (or 1)
  Vector center_;                 // μw of the evaluation in chunks, for the workers' centred()
  std::uint64_t evaluation_ = 0;  // its number
  SimdPath path_ = std::is_same_v<Scalar, double> ? widest_simd_path() : SimdPath::baseline;
  OutputWorkspace output_;
  PairWorkspace pair_;
};

}  // namespace gpmpc::detail

/// \file
/// The exact moments (10a)–(10h) for double at the hardware's speed: on an AVX2 or AVX-512
/// SimdPath the dictionaries in SIMD rows and the pair reductions in fused tiles
/// (panel_kernels.hpp); on the baseline path the flat layout for D ≤ small_dim_max
/// (flat_pair_reduction.hpp) and GEMM panels above it; the pair reductions cut into the fixed
/// chunks of PairChunks, which a ThreadPool shares out without changing a bit of the result.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/detail/exact_moment_terms.hpp"
#include "gpmpc/moments/detail/flat_pair_reduction.hpp"
#include "gpmpc/moments/detail/pair_chunks.hpp"
#include "gpmpc/moments/detail/panel_kernels.hpp"
#include "gpmpc/moments/detail/panel_pair_reduction.hpp"
#include "gpmpc/moments/moments.hpp"
#include "gpmpc/moments/simd_path.hpp"
#include "gpmpc/moments/vector_exp.hpp"
#include "gpmpc/parallel/lane_plan.hpp"
#include "gpmpc/parallel/thread_pool.hpp"

namespace gpmpc::detail {

/// The exact moments of z = g(w), w ~ N(μw, Σw), Σw ≠ 0, for double, before the clean-up of
/// Σz (symmetry, PSD, noise) that MomentEvaluatorTpl applies to every method; the formula of
/// ReferenceExactMomentsTpl (exact_moment_terms.hpp) in the layouts of the SimdPath. The
/// constructor precomputes what does not depend on (μw, Σw) into storage sized for the
/// model's capacities and sizes every workspace; evaluate() does not allocate. refresh()
/// recomputes the precomputed terms after the model was rewritten in place, without
/// allocation while its dictionaries stay within the capacities seen at construction. The
/// kernels run at the widest SimdPath the CPU supports unless set_path() chose another.
class FastExactMoments {
 public:
  using Vector = VectorXd;            ///< A dynamic vector.
  using Matrix = MatrixXd;            ///< A dynamic matrix.
  using Result = MomentsTpl<double>;  ///< The moments evaluate() writes.

  /// Keeps a reference to `model` (it must outlive this object).
  explicit FastExactMoments(const GpModel& model)
      : model_(&model),
        dim_(model.input_dim()),
        capacity_(model.max_capacity()),
        center_(VectorXd::Zero(model.input_dim())) {
    const Index nz = model.output_dim();
    terms_.reserve(static_cast<std::size_t>(nz));
    evaluations_.reserve(static_cast<std::size_t>(nz));
    for (Index i = 0; i < nz; ++i) {
      terms_.emplace_back(dim_, model.output(i).capacity());
      evaluations_.emplace_back(dim_, model.output(i).capacity());
    }
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j) pairs_.push_back(sized_pair(i, j));
    size_chunks();
    make_workspaces(1);
    refresh_terms();
    if (dim_ <= small_dim_max) flat_.emplace(model, variance_weights());
  }

  /// Recomputes every precomputed term from the model (rewritten in place: GpModelTpl's
  /// revision). Does not allocate while each output's dictionary fits the capacity it had at
  /// construction (a larger one re-sizes that output's storage).
  void refresh() {
    capacity_ = std::max(capacity_, model_->max_capacity());
    bool grown = false;
    for (Index i = 0; i < model_->output_dim(); ++i) {
      const GpOutput& o = model_->output(i);
      if (o.size() > terms(i).w.rows()) {
        terms_[static_cast<std::size_t>(i)] = OutputTerms(dim_, o.capacity());
        evaluation(i).size_for(o.capacity());
        grown = true;
      }
    }
    if (grown) {
      for (PairTerms& p : pairs_) p = sized_pair(p.i, p.j);
      size_chunks();
      make_workspaces(workspaces_.size());
    }
    refresh_terms();
    if (flat_) flat_->refresh(*model_, variance_weights());
  }

  /// The kernels' instruction set.
  /// \throws std::invalid_argument if this CPU does not support `path`.
  void set_path(SimdPath path) {
    require_simd_path(path);
    path_ = path;
  }
  /// The kernels' instruction set.
  SimdPath path() const { return path_; }

  /// The threads that share out the per-output terms, the pairs' exponents and the chunks of
  /// the pair reductions (except in the flat layout, which runs on the caller), or none
  /// (nullptr): the caller alone. Sizes a workspace per thread.
  void set_thread_pool(std::shared_ptr<ThreadPool> pool) {
    const int threads = pool ? pool->thread_count() : 1;
    make_workspaces(static_cast<std::size_t>(threads));
    deal_to_threads(threads);
    Eigen::initParallel();  // Eigen's cache-size constants, before two threads read them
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
  MomentStatus evaluate(const Eigen::Ref<const VectorXd>& mean, const MatrixXd& input_cov,
                        Result& out) {
    const Index nz = model_->output_dim();
    if (!exact::input_geometries(terms_, input_cov, evaluations_))
      return MomentStatus::covariance_not_psd;
    if (flat()) flat_->center(mean);
    for (Index i = 0; i < nz; ++i) center(i, mean);
    if (flat()) {
      const MomentStatus status = evaluate_flat(input_cov, out);
      if (status != MomentStatus::success) return status;
    } else {
      center_ = mean;
      ++evaluation_;
      const MomentStatus status = evaluate_in_chunks(input_cov, out);
      if (status != MomentStatus::success) return status;
      for (std::size_t k = 0; k < pairs_.size(); ++k)
        exact::assemble_covariance(pairs_[k].i, pairs_[k].j, pair_sums_[Index(k)],
                                   evaluation(pairs_[k].i), out);
    }
    return exact::finish(terms_, evaluations_, dim_, out);
  }

 private:
  using Panels = PanelPairReductionTpl<double>;

  // The output's terms, and its dictionary and ζ in SIMD rows (padded_rows(capacity) rows,
  // zero-padded).
  struct OutputTerms : exact::OutputTermsTpl<double> {
    OutputTerms(Index dim, Index capacity)
        : exact::OutputTermsTpl<double>(dim, capacity),
          inputs_rows(MatrixXd::Zero(padded_rows(capacity), dim)),
          zeta_rows(MatrixXd::Zero(padded_rows(capacity), dim)) {}
    MatrixXd inputs_rows;  // xτ, padded N × D
    MatrixXd zeta_rows;    // ζτ, padded N × D, set by center() on a SIMD path
  };
  using OutputEvaluation = exact::OutputEvaluationTpl<double>;
  // The pair's geometry, and the exponent of (10f), row(τ) + col(τ') + ζτᵀ Hij ζτ', that
  // every chunk of the pair reads (set by prepare_pair()).
  struct PairTerms : exact::PairGeometryTpl<double> {
    PairTerms(Index i, Index j, Index dim) : exact::PairGeometryTpl<double>(i, j, dim) {}
    VectorXd row, col;    // row(τ) with log c, padded Ni; col(τ'), padded Nj
    MatrixXd cross_rows;  // SIMD paths: (Hij ζj)ᵀ in SIMD rows, padded Nj × D
    MatrixXd cross;       // baseline: Hij ζj, D × Nj
  };
  // The output workspace, and the whitening of one block of SIMD rows.
  struct OutputWorkspace : exact::OutputWorkspaceTpl<double> {
    OutputWorkspace(Index dim, Index n_max)
        : exact::OutputWorkspaceTpl<double>(dim, n_max),
          whitened_block(VectorXd::Zero(simd_row_padding * dim)),
          inverse_diagonal(VectorXd::Zero(dim)) {}
    VectorXd whitened_block;    // L⁻¹ζ of one SIMD block of rows
    VectorXd inverse_diagonal;  // 1 / L(d, d)
  };
  using PairWorkspace = exact::PairWorkspaceTpl<double>;
  // ζ of one output as a worker thread centres it for itself (centred()).
  struct CentredCopy {
    CentredCopy(Index dim, Index n_max)
        : cols(MatrixXd::Zero(dim, n_max)), rows(MatrixXd::Zero(padded_rows(n_max), dim)) {}
    MatrixXd cols;                 // ζ, D × max N
    MatrixXd rows;                 // ζ in SIMD rows, padded max N × D (SIMD paths)
    std::uint64_t evaluation = 0;  // the evaluation it was centred for (0: none)
  };
  // The workspace of one thread of evaluate_in_chunks(), on cache lines of its own.
  struct alignas(64) ThreadWorkspace {
    ThreadWorkspace(Index dim, Index n_max, Index outputs)
        : output(dim, n_max), pair(dim, n_max), panels(n_max), inputs(outputs, {dim, n_max}) {}
    OutputWorkspace output;
    PairWorkspace pair;
    Panels::Buffers panels;
    std::vector<CentredCopy> inputs;  // per output; thread 0 reads the outputs' own instead
  };
  // ζ of one output as one thread reads it: in SIMD rows on a SIMD path (the only layout
  // centred there), in columns otherwise.
  struct CentredInputs {
    MatrixXd::ConstColsBlockXpr cols;  // D × N, baseline
    SimdRows rows;                     // SIMD paths
  };

  const OutputTerms& terms(Index i) const { return terms_[static_cast<std::size_t>(i)]; }
  const OutputEvaluation& evaluation(Index i) const {
    return evaluations_[static_cast<std::size_t>(i)];
  }
  OutputEvaluation& evaluation(Index i) { return evaluations_[static_cast<std::size_t>(i)]; }
  // Wi of output i, for the flat reduction.
  struct VarianceWeights {
    const FastExactMoments* moments;
    Eigen::Block<const MatrixXd> operator()(Index i) const {
      return moments->terms(i).variance_weight();
    }
  };
  VarianceWeights variance_weights() const { return {this}; }

  PairTerms sized_pair(Index i, Index j) const {
    PairTerms p(i, j, dim_);
    const Index ni = model_->output(i).capacity(), nj = model_->output(j).capacity();
    p.row = VectorXd::Zero(padded_rows(ni));
    p.col = VectorXd::Zero(padded_rows(nj));
    p.cross_rows = MatrixXd::Zero(padded_rows(nj), dim_);
    p.cross = MatrixXd::Zero(dim_, nj);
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

  // The chunks of every pair, for the outputs' capacities.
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
    const auto nz = static_cast<Index>(terms_.size());
    auto cost = [&](Index task) {
      if (task < nz) return 3.5 * double(terms(task).size);
      const PairTerms& p = pairs_[static_cast<std::size_t>(task - nz)];
      const Index ni = terms(p.i).size, nj = terms(p.j).size;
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
    for (Index i = 0; i < model_->output_dim(); ++i) {
      OutputTerms& t = terms_[static_cast<std::size_t>(i)];
      t.refresh(model_->output(i));
      t.inputs_rows.setZero();
      t.inputs_rows.topRows(t.size) = model_->output(i).inputs();
    }
    for (PairTerms& p : pairs_) p.refresh(terms(p.i), terms(p.j));
    chunks_->rebuild(static_cast<Index>(pairs_.size()), [this](Index k) {
      const PairTerms& p = pairs_[static_cast<std::size_t>(k)];
      return PairChunks::PairShape{terms(p.i).size, terms(p.j).size, p.i == p.j};
    });
    deal_setup_steps();
  }

  // ζ = x − μw of output i into zeta_rows on a SIMD path, into zeta_t otherwise.
  void center(Index i, const Eigen::Ref<const VectorXd>& mean) {
    OutputTerms& t = terms_[static_cast<std::size_t>(i)];
    center_into(t, mean, t.zeta_t, t.zeta_rows);
  }
  void center_into(const OutputTerms& t, const Eigen::Ref<const VectorXd>& mean, MatrixXd& cols,
                   MatrixXd& rows) const {
    const Index n = t.size;
    if (simd_pairs()) {
      const Index padded = padded_rows(n);
      rows.topRows(padded) = t.inputs_rows.topRows(padded).rowwise() - mean.transpose();
      return;
    }
    cols.leftCols(n) = t.inputs_t.leftCols(n).colwise() - mean;
  }

  // ζ of output i as `thread` reads it after center(): thread 0 (the caller of evaluate())
  // the output's own, a worker its copy, centred at its first use in each evaluation. A worker
  // that read the caller's ζ would pull it over from the caller's core at every evaluation,
  // and the caller's next centring would have to take it back.
  CentredInputs centred(Index i, int thread) {
    const OutputTerms& t = terms(i);
    if (thread == 0) return {t.zeta(), simd_rows(t)};
    CentredCopy& c =
        workspaces_[static_cast<std::size_t>(thread)].inputs[static_cast<std::size_t>(i)];
    if (c.evaluation != evaluation_) {
      center_into(t, center_, c.cols, c.rows);
      c.evaluation = evaluation_;
    }
    return {std::as_const(c.cols).leftCols(t.size), {c.rows.data(), c.rows.rows(), t.size}};
  }
  static SimdRows simd_rows(const OutputTerms& t) {
    return {t.zeta_rows.data(), t.zeta_rows.rows(), t.size};
  }

  // (10a,d,e) for output i with its centred inputs z: μg,i, Σwg[:, i] and Gi into `out`, qi
  // and its terms into evaluation(i), in `ws`. After input_geometry(i). False if Σw + Λi is
  // not positive definite.
  bool output_moments(Index i, const CentredInputs& z, const MatrixXd& input_cov, Result& out,
                      OutputWorkspace& ws) {
    const OutputTerms& t = terms(i);
    OutputEvaluation& e = evaluation(i);
    if (t.size == 0) {
      exact::prior_moments(i, t, e, out);
      return true;
    }
    if (!exact::factor_input_at(t, input_cov, ws)) return false;
    whitened_half_norms(z, ws);  // qτ = exp(log c − ½‖L⁻¹ζτ‖²)
    exp_shifted_inplace(ws.beta_q.data(), exact::log_amplitude(t, e), t.size, path_);
    exact::output_mean_terms(i, model_->output(i), t, e, ws, out);
    weighted_sum(z, ws.beta_q.head(t.size), ws.gain);
    exact::output_cross_moments(i, input_cov, ws, out);
    return true;
  }

  // −½‖L⁻¹ζτ‖² of (10a) for every τ of the centred inputs z into ws.beta_q, L the factor in
  // ws.cov_plus_lambda_llt: a block of SIMD rows at a time on a SIMD path.
  void whitened_half_norms(const CentredInputs& z, OutputWorkspace& ws) const {
    const auto& llt = ws.cov_plus_lambda_llt;
    if (simd_pairs()) {
      const MatrixXd& l = llt.lower();
      ws.inverse_diagonal = l.diagonal().cwiseInverse();
      whitened_half_norm(path_, z.rows, l.data(), l.outerStride(), ws.inverse_diagonal.data(), dim_,
                         ws.whitened_block.data(), ws.beta_q.data());
      return;
    }
    auto y = ws.whitened_zeta.leftCols(z.cols.cols());
    y = z.cols;
    llt.solve_lower_in_place(y);
    ws.beta_q.head(y.cols()) = -0.5 * y.colwise().squaredNorm().transpose();
  }

  // sum = Σ_τ w(τ) ζτ (D) over the centred inputs z, from the layout centred on this path.
  template <typename Weights>
  void weighted_sum(const CentredInputs& z, const Weights& w, VectorXd& sum) const {
    if (simd_pairs()) {
      const Eigen::Map<const MatrixXd, 0, Eigen::OuterStride<>> rows(
          z.rows.data, z.rows.size, dim_, Eigen::OuterStride<>(z.rows.stride));
      sum.noalias() = rows.transpose() * w;
      return;
    }
    sum.noalias() = z.cols * w;
  }

  // Whether the pairs are reduced in the flat layout of flat_: the baseline path with
  // D ≤ small_dim_max, where the GEMM panels' set-up for depth-D products would cost more than
  // the products (on a SIMD path the tiles have no set-up and win at every size).
  bool flat() const { return flat_.has_value() && path_ == SimdPath::baseline; }
  // Whether (10f,g) take the fused SIMD tiles: a SIMD path.
  bool simd_pairs() const { return !flat() && path_ != SimdPath::baseline; }

  // The flat layout: the outputs' terms, then each pair reduced whole, on the caller (in the
  // workspace of thread 0).
  MomentStatus evaluate_flat(const MatrixXd& input_cov, Result& out) {
    const Index nz = model_->output_dim();
    for (Index i = 0; i < nz; ++i)
      if (!output_moments(i, centred(i, 0), input_cov, out, workspaces_.front().output))
        return MomentStatus::covariance_not_psd;
    for (std::size_t k = 0; k < pairs_.size(); ++k) {
      const PairTerms& p = pairs_[k];
      double s = 0;
      if (!flat_pair_reduction(Index(k), p, input_cov, s)) return MomentStatus::covariance_not_psd;
      exact::assemble_covariance(p.i, p.j, s, evaluation(p.i), out);
    }
    return MomentStatus::success;
  }

  // (10f,g) of pair k = p in the flat layout into `result`: sum(Cii ∘ Wi) for i = j,
  // βiᵀCijβj otherwise. After output_moments() of both outputs. False if M is not positive
  // definite.
  bool flat_pair_reduction(Index k, const PairTerms& p, const MatrixXd& input_cov, double& result) {
    const OutputTerms& a = terms(p.i);
    const OutputTerms& b = terms(p.j);
    const OutputEvaluation& ea = evaluation(p.i);
    const OutputEvaluation& eb = evaluation(p.j);
    PairWorkspace& ws = workspaces_.front().pair;
    const Index ni = a.size, nj = b.size;
    result = 0;
    if (ni == 0 || nj == 0) return true;  // Qij has no entry
    double log_c;
    if (!exact::pair_forms<double>(p, ea, eb, input_cov, ws, log_c)) return false;
    exact::half_quadratic_form(p.s_i, ea, a.zeta(), ws, ws.row.head(ni));
    if (p.i == p.j)
      ws.col.head(ni) = ws.row.head(ni);
    else
      exact::half_quadratic_form(p.s_j, eb, b.zeta(), ws, ws.col.head(nj));
    ws.row.head(ni) = ws.row.head(ni).array() + log_c;
    auto hz = ws.cross_zeta.leftCols(nj);
    multiply_into(hz, ws.cross_form, b.zeta());
    result = flat_->reduce(k, p.i, p.j, hz, ws.row, ws.col, ea.q.data(), eb.q.data());
    return true;
  }

  // (10a,d,e) of every output and (10f,g) of every pair into pair_sums_ after center(): first
  // the outputs' terms and the pairs' exponents, then the chunks of the pairs, each step on
  // the pool if there is one and the pairs are large enough, its items as the plans dealt them.
  MomentStatus evaluate_in_chunks(const MatrixXd& input_cov, Result& out) {
    ThreadPool* pool = chunks_->worth_sharing() ? pool_.get() : nullptr;
    const auto nz = static_cast<Index>(terms_.size());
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
  bool prepare_pair(PairTerms& p, const MatrixXd& input_cov, int thread, PairWorkspace& ws) {
    const OutputEvaluation& ea = evaluation(p.i);
    const OutputEvaluation& eb = evaluation(p.j);
    const Index ni = terms(p.i).size, nj = terms(p.j).size;
    if (ni == 0 || nj == 0) return true;  // Qij has no entry
    double log_c;
    if (!exact::pair_forms<double>(p, ea, eb, input_cov, ws, log_c)) return false;
    const CentredInputs za = centred(p.i, thread), zb = centred(p.j, thread);
    if (!simd_pairs()) {
      exact::half_quadratic_form(p.s_i, ea, za.cols, ws, p.row.head(ni));
      if (p.i == p.j)
        p.col.head(ni) = p.row.head(ni);
      else
        exact::half_quadratic_form(p.s_j, eb, zb.cols, ws, p.col.head(nj));
      p.row.head(ni).array() += log_c;
      auto hz = p.cross.leftCols(nj);
      multiply_into(hz, ws.cross_form, zb.cols);
      return true;
    }
    // With i = j: col(τ) = ½ζτᵀ(Hii − Pi)ζτ and row = col + c0.
    exact::self_form(p.s_i, ea, ws.g, ws.self_form);
    if (p.i == p.j) {
      const Index padded = padded_rows(ni);
      detail::half_quadratic_form(path_, za.rows, ws.self_form.data(), dim_, 0.0, p.col.data());
      p.row.head(padded) = p.col.head(padded).array() + log_c;
    } else {
      detail::half_quadratic_form(path_, za.rows, ws.self_form.data(), dim_, log_c, p.row.data());
      exact::self_form(p.s_j, eb, ws.g, ws.other_self_form);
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
    const OutputTerms& a = terms(p.i);
    const OutputTerms& b = terms(p.j);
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
    Panels::Buffers& buffers = workspaces_[static_cast<std::size_t>(thread)].panels;
    if (p.i == p.j)
      return Panels::same_output_columns(path_, za.cols, p.cross.leftCols(a.size), p.row, p.col,
                                         a.variance_weight(), ea.q.head(a.size), c_begin, c_end,
                                         buffers);
    return Panels::cross_output_columns(path_, za.cols, p.cross.leftCols(b.size), p.row, p.col,
                                        ea.beta_q.head(a.size), eb.beta_q.head(b.size), c_begin,
                                        c_end, buffers);
  }

  const GpModel* model_;
  Index dim_;
  Index capacity_;  // the largest dictionary the workspaces hold
  std::vector<OutputTerms> terms_;
  std::vector<OutputEvaluation> evaluations_;  // per output, rewritten by every evaluation
  std::vector<PairTerms> pairs_;               // (i, j ≥ i), i = 0..nz−1, j = i..nz−1
  std::optional<FlatPairReduction> flat_;      // D ≤ small_dim_max only
  // The chunks of the pair reductions, their pair sums, the threads that share them out and a
  // workspace per thread.
  std::optional<PairChunks> chunks_;
  VectorXd pair_sums_;
  std::vector<Index> setup_order_;  // scratch of deal_setup_steps()
  LanePlan setup_plan_;             // outputs 0..nz−1 and pairs nz + k, dealt to the threads
  std::vector<CacheLineSlot<bool>> set_up_ok_;  // by output, then pair: its step succeeded
  std::shared_ptr<ThreadPool> pool_;
  std::vector<ThreadWorkspace> workspaces_;  // one per thread of the pool (or 1)
  VectorXd center_;               // μw of the evaluation in chunks, for the workers' centred()
  std::uint64_t evaluation_ = 0;  // its number
  SimdPath path_ = widest_simd_path();
};

}  // namespace gpmpc::detail

/// \file
/// The reduction of (10f,g) over one output pair for small input dimensions (D ≤
/// small_dim_max, double, the baseline SimdPath): the flat layout of the exact moments'
/// Cij = Qij − qiqjᵀ (MomentEvaluatorTpl; the SIMD paths take the fused tiles of
/// panel_kernels.hpp at every D).
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

#include "gpmpc/fwd.hpp"
#include "gpmpc/gp/gp_model.hpp"
#include "gpmpc/moments/vector_exp.hpp"

namespace gpmpc::detail {

/// With so short an inner dimension a GEMM panel costs more than the exponentials, and the
/// columns of Cii's lower triangle are too short to keep a SIMD expm1 busy. So the exponents
/// r = log Qij − log qi − log qj are laid out flat — Cii's lower triangle column by column, or
/// Cij whole, the cross term ζτᵀHijζτ' as D axpys over contiguous ζ columns — turned into
/// e^r − 1 in long runs, scaled by qiτ qjτ' and reduced by one dot product with the pair's
/// constant weights, stored in the same order: 2Wi below the diagonal and Wi on it
/// (sum(Cii ∘ Wi), Wi = Ki⁻¹ − βiβiᵀ), or βiβjᵀ column by column (βiᵀCijβj). Sized at
/// construction; reduce() does not allocate.
class FlatPairReduction {
 public:
  /// Entries exponentiated per run at most (or the largest dictionary, if longer).
  static constexpr Index run_max = 4096;

  /// The dictionaries of `model` one coordinate per column and the weights of every pair
  /// (i, j ≥ i), in the order i = 0..nz−1, j = i..nz−1; `variance_weights(i)` is Wi (Ni × Ni).
  /// The storage is sized for the outputs' capacities.
  template <typename VarianceWeights>
  FlatPairReduction(const GpModel& model, const VarianceWeights& variance_weights) {
    const Index nz = model.output_dim();
    for (Index i = 0; i < nz; ++i) {
      const Index capacity = model.output(i).capacity();
      inputs_.push_back(MatrixXd::Zero(capacity, model.input_dim()));
      centered_inputs_.push_back(MatrixXd::Zero(capacity, model.input_dim()));
      sizes_.push_back(0);
    }
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j)
        pair_weights_.push_back(VectorXd::Zero(weight_count(model, i, j, /*capacity=*/true)));
    run_.setZero(std::max(model.max_capacity(), run_max));
    scale_.setZero(run_.size());
    refresh(model, variance_weights);
  }

  /// Copies the dictionaries and recomputes the weights of `model` (the constructor's, changed
  /// in place). Does not allocate while every dictionary fits the capacity of construction.
  template <typename VarianceWeights>
  void refresh(const GpModel& model, const VarianceWeights& variance_weights) {
    const Index nz = model.output_dim();
    for (Index i = 0; i < nz; ++i) {
      const auto si = static_cast<std::size_t>(i);
      const Index n = model.output(i).size();
      if (n > inputs_[si].rows()) {
        inputs_[si].setZero(n, model.input_dim());
        centered_inputs_[si].setZero(n, model.input_dim());
      }
      sizes_[si] = n;
      inputs_[si].topRows(n) = model.output(i).inputs();
    }
    std::size_t pair = 0;
    for (Index i = 0; i < nz; ++i)
      for (Index j = i; j < nz; ++j, ++pair) {
        VectorXd& w = pair_weights_[pair];
        if (w.size() < weight_count(model, i, j, false))
          w.setZero(weight_count(model, i, j, false));
        write_weights(model, variance_weights, i, j, w);
      }
    if (run_.size() < model.max_dictionary_size()) {
      run_.setZero(model.max_dictionary_size());
      scale_.setZero(run_.size());
    }
  }

  /// ζτᵀ = (xτ − μw)ᵀ of every output: the rows of its centred dictionary.
  void center(const Eigen::Ref<const VectorXd>& mean) {
    for (std::size_t i = 0; i < inputs_.size(); ++i) {
      auto centered = centered_inputs_[i].topRows(sizes_[i]);
      centered = inputs_[i].topRows(sizes_[i]);
      centered.rowwise() -= mean.transpose();
    }
  }

  /// sum(Cii ∘ Wi) (i = j) or βiᵀCijβj (i ≠ j) for the pair of index `pair` (constructor
  /// order), from r = row[τ] + col[τ'] + ζτᵀ cross[:, τ'], with cross = Hij ζj (D × Nj), row,
  /// col of sizes Ni, Nj and q_i, q_j = qi, qj of (10a); e^r − 1 by the baseline path's kernel
  /// (the SIMD paths take the tiles instead). After center().
  double reduce(Index pair, Index i, Index j, const Eigen::Ref<const MatrixXd>& cross,
                const VectorXd& row, const VectorXd& col, const double* q_i, const double* q_j) {
    const MatrixXd& zeta = centered_inputs_[static_cast<std::size_t>(i)];  // first ni rows
    const VectorXd& weights = pair_weights_[static_cast<std::size_t>(pair)];
    const Index ni = sizes_[static_cast<std::size_t>(i)], nj = cross.cols(), dim = zeta.cols();
    double result = 0;
    Index filled = 0, reduced = 0;  // entries waiting in run_; entries already reduced
    auto flush = [&] {
      expm1_shifted_inplace(run_.data(), 0.0, filled, SimdPath::baseline);
      result += (run_.head(filled).array() * scale_.head(filled).array() *
                 weights.segment(reduced, filled).array())
                    .sum();
      reduced += filled;
      filled = 0;
    };
    for (Index c = 0; c < nj; ++c) {
      const Index first = i == j ? c : 0, len = ni - first;
      if (filled + len > run_.size()) flush();
      // Plain loops: a column can be a few entries, where Eigen's per-expression set-up
      // (alignment peeling, size dispatch) costs more than the adds themselves.
      double* __restrict run = run_.data() + filled;
      double* __restrict scale = scale_.data() + filled;
      const double* __restrict row_first = row.data() + first;
      const double* __restrict q_first = q_i + first;
      const double col_c = col[c], q_c = q_j[c];
      for (Index r = 0; r < len; ++r) run[r] = row_first[r] + col_c;
      for (Index r = 0; r < len; ++r) scale[r] = q_first[r] * q_c;
      for (Index d = 0; d < dim; ++d) {
        const double h = cross(d, c);
        const double* __restrict z = zeta.col(d).data() + first;
        for (Index r = 0; r < len; ++r) run[r] += h * z[r];
      }
      filled += len;
    }
    flush();
    return result;
  }

 private:
  // Entries of pair (i, j)'s weights: Ni(Ni + 1)/2 for i = j, Ni·Nj otherwise, with N the
  // dictionary sizes or (capacity) the capacities.
  static Index weight_count(const GpModel& model, Index i, Index j, bool capacity) {
    const auto& a = model.output(i);
    const auto& b = model.output(j);
    const Index ni = capacity ? a.capacity() : a.size(), nj = capacity ? b.capacity() : b.size();
    return i == j ? ni * (ni + 1) / 2 : ni * nj;
  }

  // The weights of pair (i, j) into the head of `w`: βjτ' βi column by column (i ≠ j), or Wi's
  // lower triangle column by column with the entries below the diagonal doubled (i = j).
  template <typename VarianceWeights>
  static void write_weights(const GpModel& model, const VarianceWeights& variance_weights, Index i,
                            Index j, VectorXd& w) {
    const auto beta_i = model.output(i).beta();
    const auto beta_j = model.output(j).beta();
    const Index ni = beta_i.size(), nj = beta_j.size();
    if (i != j) {
      for (Index c = 0; c < nj; ++c) w.segment(c * ni, ni) = beta_j[c] * beta_i;
      return;
    }
    const auto wi = variance_weights(i);
    for (Index c = 0, k = 0; c < ni; ++c)
      for (Index r = c; r < ni; ++r, ++k) w[k] = r == c ? wi(c, c) : 2 * wi(r, c);
  }

  std::vector<MatrixXd> inputs_;           // N × D dictionary of each output (capacity rows)
  std::vector<MatrixXd> centered_inputs_;  // ζᵀ = dictionary − 1μwᵀ of each output (as inputs_)
  std::vector<Index> sizes_;               // N of each output
  std::vector<VectorXd> pair_weights_;  // per pair, in the layout of the runs
  VectorXd run_;                        // exponents r of a run, then e^r − 1
  VectorXd scale_;                      // qiτ qjτ' of each entry of the run
};

}  // namespace gpmpc::detail

// The exponentials of vector_exp.hpp, written once over the vector type `Simd` of the
// namespace this file is included in (detail/simd_vector.hpp): Cody–Waite reduction
// x = k ln2 + r, |r| ≤ ln2/2, and the degree-12 Taylor polynomial of e^r by Estrin's scheme
// (short dependency chains). Relative error ≤ 2.2 ε on [kExpLowest, kExpHighest];
// tests/moments_test.cpp checks each set's kernel. Included by vector_exp.hpp only.

using V = Simd::V;

/// exp of each lane, clamped to [kExpLowest, kExpHighest].
inline V exp(V x) {
  const V xc = Simd::min(Simd::max(x, Simd::set1(kExpLowest)), Simd::set1(kExpHighest));
  Simd::Pow2 two_k;
  const V k = Simd::round_log2e(xc, two_k);
  V r = Simd::nmadd(k, Simd::set1(kLn2High), xc);
  r = Simd::nmadd(k, Simd::set1(kLn2Low), r);
  const V r2 = Simd::mul(r, r), r4 = Simd::mul(r2, r2), r8 = Simd::mul(r4, r4);
  const V p01 = Simd::add(r, Simd::set1(1.0));
  const V p23 = Simd::madd(r, Simd::set1(1.0 / 6), Simd::set1(1.0 / 2));
  const V p45 = Simd::madd(r, Simd::set1(1.0 / 120), Simd::set1(1.0 / 24));
  const V p67 = Simd::madd(r, Simd::set1(1.0 / 5040), Simd::set1(1.0 / 720));
  const V p89 = Simd::madd(r, Simd::set1(1.0 / 362880), Simd::set1(1.0 / 40320));
  const V p1011 = Simd::madd(r, Simd::set1(1.0 / 39916800), Simd::set1(1.0 / 3628800));
  const V p0_3 = Simd::madd(r2, p23, p01);
  const V p4_7 = Simd::madd(r2, p67, p45);
  const V p8_11 = Simd::madd(r2, p1011, p89);
  const V p8_12 = Simd::madd(r4, Simd::set1(1.0 / 479001600), p8_11);
  const V p0_7 = Simd::madd(r4, p4_7, p0_3);
  return Simd::scale(Simd::madd(r8, p8_12, p0_7), two_k);
}

/// e^x − 1 of each lane: the reduction of exp(), then 2^k (e^r − 1) + (2^k − 1) with
/// e^r − 1 = r + r²P(r) summed without its leading 1, so that a small x keeps its relative
/// accuracy (≤ 3 ε; exact 0 at 0). Clamped to [kExpLowest, kExpm1Highest].
inline V expm1(V x) {
  const V xc = Simd::min(Simd::max(x, Simd::set1(kExpLowest)), Simd::set1(kExpm1Highest));
  Simd::Pow2 two_k;
  const V k = Simd::round_log2e(xc, two_k);
  V r = Simd::nmadd(k, Simd::set1(kLn2High), xc);
  r = Simd::nmadd(k, Simd::set1(kLn2Low), r);
  const V r2 = Simd::mul(r, r), r4 = Simd::mul(r2, r2), r8 = Simd::mul(r4, r4);
  // P(r) = Σ_{n=0..10} r^n / (n + 2)!
  const V p01 = Simd::madd(r, Simd::set1(1.0 / 6), Simd::set1(1.0 / 2));
  const V p23 = Simd::madd(r, Simd::set1(1.0 / 120), Simd::set1(1.0 / 24));
  const V p45 = Simd::madd(r, Simd::set1(1.0 / 5040), Simd::set1(1.0 / 720));
  const V p67 = Simd::madd(r, Simd::set1(1.0 / 362880), Simd::set1(1.0 / 40320));
  const V p89 = Simd::madd(r, Simd::set1(1.0 / 39916800), Simd::set1(1.0 / 3628800));
  const V p0_3 = Simd::madd(r2, p23, p01);
  const V p4_7 = Simd::madd(r2, p67, p45);
  const V p8_10 = Simd::madd(r2, Simd::set1(1.0 / 479001600), p89);
  const V p = Simd::madd(r8, p8_10, Simd::madd(r4, p4_7, p0_3));
  const V em1_r = Simd::madd(r2, p, r);  // e^r − 1
  const V scale = Simd::power(two_k);
  return Simd::madd(scale, em1_r, Simd::sub(scale, Simd::set1(1.0)));
}

/// exp(), or expm1() if Minus1.
template <bool Minus1>
inline V exp_or_expm1(V x) {
  if constexpr (Minus1)
    return expm1(x);
  else
    return exp(x);
}

/// exp(e[i..] + row[i..] + c) of one vector (e^x − 1 if Minus1; without the row if !WithRow),
/// summed (e + row) + c, in this order everywhere (also in the tail).
template <bool WithRow, bool Minus1>
inline V exp_of_sum_at(const double* e, const double* row, V c, Index i) {
  const V x = Simd::loadu(e + i);
  if constexpr (WithRow)
    return exp_or_expm1<Minus1>(Simd::add(Simd::add(x, Simd::loadu(row + i)), c));
  else
    return exp_or_expm1<Minus1>(Simd::add(x, c));
}

/// e[i] ← exp(e[i] + row[i] + c) for 0 ≤ i < n (without row[i] if !WithRow; e^x − 1 if
/// Minus1): two independent vectors per iteration for ILP, the tail through one vector.
template <bool WithRow, bool Minus1 = false>
inline void exp_of_sum(double* e, const double* row, double c, Index n) {
  constexpr Index lanes = Simd::lanes;
  const V cc = Simd::set1(c);
  Index i = 0;
  for (; i + 2 * lanes <= n; i += 2 * lanes) {
    const V a = exp_of_sum_at<WithRow, Minus1>(e, row, cc, i);
    const V b = exp_of_sum_at<WithRow, Minus1>(e, row, cc, i + lanes);
    Simd::storeu(e + i, a);
    Simd::storeu(e + i + lanes, b);
  }
  for (; i + lanes <= n; i += lanes)
    Simd::storeu(e + i, exp_of_sum_at<WithRow, Minus1>(e, row, cc, i));
  if (i < n) {  // the tail through one vector, zero in its unused lanes
    const Index rest = n - i;
    V x = Simd::load_partial(e + i, rest);
    if constexpr (WithRow) x = Simd::add(x, Simd::load_partial(row + i, rest));
    Simd::store_partial(e + i, exp_or_expm1<Minus1>(Simd::add(x, cc)), rest);
  }
}

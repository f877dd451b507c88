// Mean–variance propagation (12): Monte Carlo, the textbook linear recursion, AD Jacobians,
// statuses and setup errors.
#include "gpmpc/model/propagation.hpp"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <random>

#include "support/allocation_counter.hpp"
#include "support/mpc_setups.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {
using namespace gpmpc::test;

// Discrete linear model x+ = A x + B u, written generically as users write f.
struct LinearModel {
  MatrixXd a, b;
  NominalDynamics dynamics() const {
    return NominalDynamics(a.rows(), b.cols(),
                           [a = a, b = b](const auto& x, const auto& u, auto& xn) {
                             using S = typename std::decay_t<decltype(x)>::Scalar;
                             for (Index r = 0; r < a.rows(); ++r) {
                               S v(0);
                               for (Index c = 0; c < a.cols(); ++c) v += a(r, c) * x[c];
                               for (Index c = 0; c < b.cols(); ++c) v += b(r, c) * u[c];
                               xn[r] = v;
                             }
                           });
  }
};

LinearModel example_linear() {
  LinearModel m{MatrixXd(2, 2), MatrixXd(2, 1)};
  m.a << 1.0, 0.1, -0.05, 0.95;
  m.b << 0.0, 0.1;
  return m;
}

TEST(Propagation, LinearModelWithZeroDataGpIsTheTextbookRecursion) {
  const LinearModel lin = example_linear();
  // Two prior GPs (no data): z ~ N(0, σg²) each, plus their noise σv² with Noise::include.
  std::vector<GpOutput> outs;
  outs.emplace_back(SeArdHyperparameters{0.3, VectorXd::Ones(3), 0.1}, RowMatrixX<double>(0, 3),
                    VectorXd(0));
  outs.emplace_back(SeArdHyperparameters{0.2, VectorXd::Ones(3), 0.05}, RowMatrixX<double>(0, 3),
                    VectorXd(0));
  auto gp = std::make_shared<const GpModel>(std::move(outs));
  GpSystem system(lin.dynamics(), gp, MatrixXd::Identity(2, 2), MatrixXd::Identity(3, 3));
  MatrixXd k(1, 2);
  k << 0.8, 0.4;
  system.set_feedback_gain(k).set_gp_noise(Noise::include);
  MatrixXd extra(2, 2);
  extra << 0.01, 0.002, 0.002, 0.03;
  system.set_process_noise(extra);

  const Index np = 12;
  Propagator propagator(system, np);
  Trajectory t = propagator.make_trajectory();
  VectorXd x0(2);
  x0 << 0.5, -0.2;
  MatrixXd inputs(1, np);
  for (Index i = 0; i < np; ++i) inputs(0, i) = std::sin(0.3 * double(i));
  for (MomentMethod method :
       {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
    ASSERT_EQ(propagator.propagate(method, x0, inputs, t), PropagationStatus::success);
    const MatrixXd acl = lin.a - lin.b * k;
    const MatrixXd sigma_v =
        extra + VectorXd((VectorXd(2) << 0.09 + 0.01, 0.04 + 0.0025).finished())
                    .asDiagonal()
                    .toDenseMatrix();
    VectorXd mu = x0;
    MatrixXd sigma = MatrixXd::Zero(2, 2);
    for (Index i = 0; i < np; ++i) {
      mu = lin.a * mu + lin.b * inputs.col(i);
      sigma = acl * sigma * acl.transpose() + sigma_v;
      EXPECT_LT((t.state_mean[std::size_t(i + 1)] - mu).norm(), 1e-14) << "stage " << i;
      EXPECT_LT((t.state_cov[std::size_t(i + 1)] - sigma).norm(), 1e-14 * sigma.norm())
          << "stage " << i;
    }
  }
}

// Linear f plus a GP: one step of (12) with exact moments is exact, so it must match Monte
// Carlo sampling of x, of the GP posterior at each sampled input, and of the feedback input.
TEST(Propagation, OneExactStepMatchesMonteCarlo) {
  std::mt19937_64 rng(2024);
  const LinearModel lin = example_linear();
  RandomGpSettings gp_opt;
  gp_opt.input_half_width = 1.0;
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 2, {30, 12}, gp_opt));
  // The GP sees (x2, u); its two outputs enter both states.
  MatrixXd s = MatrixXd::Zero(2, 3);
  s(0, 1) = 1;
  s(1, 2) = 1;
  MatrixXd bd(2, 2);
  bd << 0.1, 0.0, 0.2, 0.15;
  GpSystem system(lin.dynamics(), gp, bd, s);
  MatrixXd k(1, 2);
  k << 0.6, 0.9;
  system.set_feedback_gain(k);

  VectorXd mu_x(2);
  mu_x << 0.3, -0.4;
  MatrixXd sigma_x(2, 2);
  sigma_x << 0.25, 0.05, 0.05, 0.16;
  MatrixXd mu_u(1, 1);
  mu_u << 0.2;
  Propagator propagator(system, 1);
  Trajectory t = propagator.make_trajectory();
  ASSERT_EQ(propagator.propagate(MomentMethod::exact, mu_x, sigma_x, mu_u, t),
            PropagationStatus::success);
  const VectorXd mean = t.state_mean[1];
  const MatrixXd cov = t.state_cov[1];

  const Index n = 100000;
  const MatrixXd l = sigma_x.llt().matrixL();
  std::normal_distribution<double> normal;
  MatrixXd samples(2, n);
  VectorXd work(gp->max_dictionary_size());
  for (Index m = 0; m < n; ++m) {
    const VectorXd x = mu_x + l * VectorXd::NullaryExpr(2, [&] { return normal(rng); });
    const VectorXd u = mu_u.col(0) - k * (x - mu_x);
    VectorXd w(3);
    w << x, u;
    const VectorXd wt = s * w;
    VectorXd z(2);
    for (Index o = 0; o < 2; ++o)
      z[o] = gp->output(o).mean(wt) + std::sqrt(gp->output(o).variance(
                                          wt, Noise::exclude, work.head(gp->output(o).size()))) *
                                          normal(rng);
    samples.col(m) = lin.a * x + lin.b * u + bd * z;
  }
  const VectorXd sample_mean = samples.rowwise().mean();
  const MatrixXd centred = samples.colwise() - sample_mean;
  // 5 standard errors per check: a false failure has probability ~6e-7 (and the seed is fixed).
  for (Index a = 0; a < 2; ++a) {
    const double se = std::sqrt(centred.row(a).squaredNorm() / double(n - 1) / double(n));
    EXPECT_NEAR(mean[a], sample_mean[a], 5 * se) << "mean " << a;
    for (Index b = 0; b <= a; ++b) {
      const VectorXd prod = centred.row(a).cwiseProduct(centred.row(b)).transpose();
      const double c = prod.mean();
      const double se_c = std::sqrt((prod.array() - c).square().sum() / double(n - 1) / double(n));
      EXPECT_NEAR(cov(a, b), c, 5 * se_c) << "cov " << a << "," << b;
    }
  }
}

TEST(Propagation, DoesNotAllocateAfterSetup) {
  std::mt19937_64 rng(9);
  NominalDynamics vdp(2, 1, [](const auto& x, const auto& u, auto& xn) {
    xn[0] = x[0] + 0.02 * x[1];
    xn[1] = x[1] + 0.02 * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
  });
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 3, {20, 7}));
  GpSystem system(vdp, gp, (MatrixXd(2, 2) << 0, 0.01, 0.02, 0.01).finished(),
                  MatrixXd::Identity(3, 3));
  system.set_feedback_gain((MatrixXd(1, 2) << 0.3, 0.5).finished());
  Propagator propagator(system, 30);
  Trajectory t = propagator.make_trajectory();
  const VectorXd x0 = VectorXd::Constant(2, 0.2);
  const MatrixXd inputs = MatrixXd::Constant(1, 30, 0.1);
  for (MomentMethod method :
       {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
    PropagationStatus status = PropagationStatus::success;
    const long n =
        allocations_during([&] { status = propagator.propagate(method, x0, inputs, t); });
    EXPECT_EQ(status, PropagationStatus::success);
    EXPECT_EQ(n, 0) << "method " << int(method);
  }
}

TEST(Propagation, CovarianceStaysSymmetricPsdOnALongNonlinearHorizon) {
  std::mt19937_64 rng(7);
  // Van der Pol with explicit Euler, a GP on (x2) entering the velocity.
  NominalDynamics vdp(2, 1, [](const auto& x, const auto& u, auto& xn) {
    const double ts = 0.02;
    xn[0] = x[0] + ts * x[1];
    xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
  });
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 1, {20}));
  MatrixXd s = MatrixXd::Zero(1, 3);
  s(0, 1) = 1;
  GpSystem system(vdp, gp, (MatrixXd(2, 1) << 0, 0.02).finished(), s);
  system.set_gp_noise(Noise::include);
  const Index np = 60;
  Propagator propagator(system, np);
  Trajectory t = propagator.make_trajectory();
  const MatrixXd inputs = MatrixXd::Constant(1, np, 0.5);
  for (MomentMethod method : {MomentMethod::taylor, MomentMethod::exact}) {
    ASSERT_EQ(propagator.propagate(method, VectorXd::Constant(2, 0.4), inputs, t),
              PropagationStatus::success);
    for (Index i = 1; i <= np; ++i) {
      const MatrixXd& c = t.state_cov[std::size_t(i)];
      EXPECT_EQ(c, c.transpose());
      EXPECT_GE(Eigen::SelfAdjointEigenSolver<MatrixXd>(c).eigenvalues().minCoeff(), -1e-15);
    }
    // The variance grows: the GP noise enters every step.
    EXPECT_GT(t.state_cov[std::size_t(np)](1, 1), t.state_cov[1](1, 1));
  }
}

// Stages whose exact moments are not resolved in double precision are propagated and counted:
// a dense 300-point dictionary with σv = 1e-6 σg (cond(K) ≈ 1e14) flags the stages once Σx
// has grown, the same system on a well-conditioned GP flags none.
TEST(Propagation, CountsTheStagesWithInaccurateMoments) {
  NominalDynamics vdp(2, 1, [](const auto& x, const auto& u, auto& xn) {
    const double ts = 0.02;
    xn[0] = x[0] + ts * x[1];
    xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
  });
  MatrixXd s = MatrixXd::Zero(1, 3);
  s(0, 1) = 1;
  const Index np = 30;
  const MatrixXd inputs = MatrixXd::Constant(1, np, 0.5);
  const MatrixXd cov0 = 0.01 * MatrixXd::Identity(2, 2);
  std::mt19937_64 rng(12);
  RandomGpSettings dense;
  dense.signal_std_min = dense.signal_std_max = 30;
  dense.lengthscale_min = dense.lengthscale_max = 2;
  dense.noise_std_min = dense.noise_std_max = 3e-5;
  for (const bool ill : {true, false}) {
    RandomGpSettings settings = ill ? dense : RandomGpSettings{};
    auto gp = std::make_shared<const GpModel>(
        GpModel({test::random_gp_output(rng, 1, ill ? 300 : 20, settings)}));
    GpSystem system(vdp, gp, (MatrixXd(2, 1) << 0, 0.02).finished(), s);
    Propagator propagator(system, np);
    Trajectory t = propagator.make_trajectory();
    ASSERT_EQ(
        propagator.propagate(MomentMethod::exact, VectorXd::Constant(2, 0.4), cov0, inputs, t),
        PropagationStatus::success);
    if (ill) {
      EXPECT_GT(t.inaccurate_stages, 0);
    } else {
      EXPECT_EQ(t.inaccurate_stages, 0);
    }
    ASSERT_EQ(
        propagator.propagate(MomentMethod::taylor, VectorXd::Constant(2, 0.4), cov0, inputs, t),
        PropagationStatus::success);
    EXPECT_EQ(t.inaccurate_stages, 0);  // the flag is the exact moments'
  }
}

// QArm-like structure: the GP's 3 outputs enter 3 of 8 states, so Σx(1) = Bd Σz Bdᵀ has rank 3:
// singular but valid, and must not be reported as indefinite.
TEST(Propagation, AcceptsASingularCovariance) {
  std::mt19937_64 rng(21);
  const Index nx = 8, nu = 4;
  MatrixXd a = MatrixXd::Identity(nx, nx), b = MatrixXd::Zero(nx, nu);
  a.topRightCorner(4, 4) = 0.1 * MatrixXd::Identity(4, 4);
  b.topRows(4) = 0.005 * MatrixXd::Identity(4, 4);
  b.bottomRows(4) = 0.1 * MatrixXd::Identity(4, 4);
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 12, {30, 10, 20}));
  MatrixXd bd = MatrixXd::Zero(nx, 3);
  bd.block(4, 0, 3, 3) = 0.1 * MatrixXd::Identity(3, 3);
  GpSystem system(linear_dynamics(a, b), gp, bd, MatrixXd::Identity(12, 12));
  Propagator propagator(system, 5);
  Trajectory t = propagator.make_trajectory();
  for (MomentMethod method : {MomentMethod::taylor, MomentMethod::exact}) {
    ASSERT_EQ(propagator.propagate(method, VectorXd::Zero(nx), MatrixXd::Ones(nu, 5), t),
              PropagationStatus::success)
        << to_string(t.status) << " at stage " << t.failed_stage;
    EXPECT_LT(Eigen::FullPivLU<MatrixXd>(t.state_cov[1]).rank(), nx);
  }
  // A clearly indefinite initial covariance is still caught at the first step.
  MatrixXd indefinite = MatrixXd::Identity(nx, nx);
  indefinite(0, 0) = -1;
  EXPECT_EQ(propagator.propagate(MomentMethod::exact, VectorXd::Zero(nx), indefinite,
                                 MatrixXd::Ones(nu, 5), t),
            PropagationStatus::covariance_not_psd);
}

// Fault injection through GpSystem::set_moment_source: a decorator of the system's own
// evaluator that corrupts the moments of one call. Moments corrupted at one stage are caught
// there by the propagation's own checks; an idle decorator changes nothing and allocates
// nothing.
struct MomentCorruption {
  enum class Kind { none, indefinite, nan_mean, fail } kind = Kind::none;
  Index at_call = 0, calls = 0;
};

class CorruptingMoments : public MomentSource {
 public:
  CorruptingMoments(const GpModel& gp, Noise noise, MomentCorruption& corruption)
      : evaluator_(gp, noise), corruption_(corruption) {}
  MomentStatus evaluate(MomentMethod method, const Eigen::Ref<const VectorXd>& mean,
                        const Eigen::Ref<const MatrixXd>& cov, Moments& m) override {
    const MomentStatus status = evaluator_.evaluate(method, mean, cov, m);
    auto& c = corruption_;
    if (status != MomentStatus::success || c.calls++ != c.at_call) return status;
    using Kind = MomentCorruption::Kind;
    if (c.kind == Kind::indefinite) m.cov.diagonal().array() = -1e3;  // Σx+ gets −10 I
    if (c.kind == Kind::nan_mean) m.mean[0] = std::nan("");
    return c.kind == Kind::fail ? MomentStatus::numerical_failure : status;
  }

 private:
  MomentEvaluator evaluator_;
  MomentCorruption& corruption_;
};

TEST(Propagation, CatchesCorruptedGpMomentsAtTheirStage) {
  std::mt19937_64 rng(5);
  const Index nx = 8, nu = 4, np = 6;
  MatrixXd a = MatrixXd::Identity(nx, nx), b = MatrixXd::Zero(nx, nu);
  a.topRightCorner(4, 4) = 0.1 * MatrixXd::Identity(4, 4);
  b.bottomRows(4) = 0.1 * MatrixXd::Identity(4, 4);
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 12, {15, 10, 12}));
  MatrixXd bd = MatrixXd::Zero(nx, 3);
  bd.block(4, 0, 3, 3) = 0.1 * MatrixXd::Identity(3, 3);
  GpSystem plain(linear_dynamics(a, b), gp, bd, MatrixXd::Identity(12, 12));
  GpSystem decorated = plain;
  MomentCorruption corruption;
  decorated.set_moment_source([&corruption](const GpModel& model, Noise noise) {
    return std::make_unique<CorruptingMoments>(model, noise, corruption);
  });
  Propagator reference(plain, np), propagator(decorated, np);
  Trajectory expected = reference.make_trajectory(), t = propagator.make_trajectory();
  const VectorXd x0 = VectorXd::Constant(nx, 0.1);
  const MatrixXd inputs = MatrixXd::Ones(nu, np);
  for (MomentMethod method :
       {MomentMethod::mean_equivalent, MomentMethod::taylor, MomentMethod::exact}) {
    ASSERT_EQ(reference.propagate(method, x0, inputs, expected), PropagationStatus::success);
    corruption = {};  // idle
    PropagationStatus status = PropagationStatus::success;
    const long n =
        allocations_during([&] { status = propagator.propagate(method, x0, inputs, t); });
    EXPECT_EQ(status, PropagationStatus::success);
    EXPECT_EQ(n, 0);
    EXPECT_EQ(corruption.calls, np);  // once per stage
    for (Index i = 0; i <= np; ++i) {
      EXPECT_EQ(t.state_mean[std::size_t(i)], expected.state_mean[std::size_t(i)]);
      EXPECT_EQ(t.state_cov[std::size_t(i)], expected.state_cov[std::size_t(i)]);
    }
    corruption = {MomentCorruption::Kind::indefinite, 3};
    EXPECT_EQ(propagator.propagate(method, x0, inputs, t), PropagationStatus::covariance_not_psd)
        << "method " << int(method);
    EXPECT_EQ(t.failed_stage, 3);
    corruption = {MomentCorruption::Kind::nan_mean, 2};
    EXPECT_EQ(propagator.propagate(method, x0, inputs, t), PropagationStatus::state_not_finite);
    EXPECT_EQ(t.failed_stage, 2);
    corruption = {MomentCorruption::Kind::fail, 4};
    EXPECT_EQ(propagator.propagate(method, x0, inputs, t), PropagationStatus::moments_failed);
    EXPECT_EQ(t.failed_stage, 4);
    EXPECT_EQ(t.moment_status, MomentStatus::numerical_failure);
  }
  // Setup misuse: a source on a system without a GP, a factory that makes no source.
  GpSystem nominal_only(linear_dynamics(a, b));
  EXPECT_THROW(nominal_only.set_moment_source(decorated.moment_source()), std::invalid_argument);
  GpSystem null_source = plain;
  null_source.set_moment_source(
      [](const GpModel&, Noise) { return std::unique_ptr<MomentSource>(); });
  EXPECT_THROW(Propagator(null_source, np), std::invalid_argument);
}

TEST(NominalLinearization, AutomaticJacobianMatchesFiniteDifferences) {
  NominalDynamics f(3, 2, [](const auto& x, const auto& u, auto& xn) {
    using std::sin;
    using std::cos;
    xn[0] = x[0] + 0.1 * sin(x[1]) * u[0];
    xn[1] = x[1] * x[2] + cos(u[1]);
    xn[2] = 2.0;  // constant: its gradient is empty in AD
  });
  NominalLinearization lin(f);
  VectorXd x(3), u(2), value(3);
  x << 0.3, -0.7, 1.2;
  u << 0.5, -0.1;
  MatrixXd jac(3, 5);
  lin.linearize(x, u, value, jac);
  const double h = 1e-6;
  for (Index c = 0; c < 5; ++c) {
    VectorXd xp = x, xm = x, up = u, um = u, fp(3), fm(3);
    if (c < 3)
      xp[c] += h, xm[c] -= h;
    else
      up[c - 3] += h, um[c - 3] -= h;
    f.evaluate(xp, up, fp);
    f.evaluate(xm, um, fm);
    EXPECT_LT((jac.col(c) - (fp - fm) / (2 * h)).norm(), 1e-8) << "column " << c;
  }
  // An analytic Jacobian replaces AD.
  f.set_jacobian([](const VectorXd&, const VectorXd&, MatrixXd& j) { j.setConstant(7.0); });
  NominalLinearization analytic(f);
  analytic.linearize(x, u, value, jac);
  EXPECT_EQ(jac, MatrixXd::Constant(3, 5, 7.0));
}

TEST(Propagation, ReportsNonFiniteInputsAndRejectsWrongSizes) {
  const LinearModel lin = example_linear();
  GpSystem system(lin.dynamics());
  Propagator propagator(system, 4);
  Trajectory t = propagator.make_trajectory();
  VectorXd x0 = VectorXd::Zero(2);
  MatrixXd inputs = MatrixXd::Zero(1, 4);
  x0[1] = std::nan("");
  EXPECT_EQ(propagator.propagate(MomentMethod::exact, x0, inputs, t),
            PropagationStatus::input_not_finite);
  x0[1] = 0;
  inputs(0, 2) = std::numeric_limits<double>::infinity();
  EXPECT_EQ(propagator.propagate(MomentMethod::exact, x0, inputs, t),
            PropagationStatus::input_not_finite);
  EXPECT_THROW(propagator.propagate(MomentMethod::exact, x0, MatrixXd::Zero(1, 3), t),
               std::invalid_argument);
  EXPECT_THROW(
      propagator.propagate(MomentMethod::exact, VectorXd::Zero(3), MatrixXd::Zero(1, 4), t),
      std::invalid_argument);
}

TEST(GpSystem, SetupErrorsNameTheMismatch) {
  const LinearModel lin = example_linear();
  std::mt19937_64 rng(1);
  auto gp = std::make_shared<const GpModel>(random_gp_model(rng, 2, {5}));
  auto message = [](auto&& make) {
    try {
      make();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no exception");
  };
  EXPECT_NE(message([&] {
              GpSystem(lin.dynamics(), gp, MatrixXd::Zero(3, 1), MatrixXd::Zero(2, 3));
            }).find("Bd must be 2 x 1"),
            std::string::npos);
  EXPECT_NE(message([&] {
              GpSystem(lin.dynamics(), gp, MatrixXd::Zero(2, 1), MatrixXd::Zero(2, 2));
            }).find("S (GP input selection) must be 2 x 3"),
            std::string::npos);
  GpSystem system(lin.dynamics());
  EXPECT_NE(
      message([&] { system.set_feedback_gain(MatrixXd::Zero(2, 2)); }).find("K (feedback gain)"),
      std::string::npos);
  EXPECT_NE(message([&] {
              system.set_process_noise(-MatrixXd::Identity(2, 2));
            }).find("not positive semi-definite"),
            std::string::npos);
  EXPECT_NE(message([&] { system.set_output_matrix(MatrixXd::Zero(1, 3)); }).find("C must be"),
            std::string::npos);
  EXPECT_THROW(NominalDynamics(20, 20, [](const auto&, const auto&, auto&) {}),
               std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc

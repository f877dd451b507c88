// Learning in the loop: online updates of the GpModel a GpSystem holds reach its LPV-MPC and
// its propagators (double and AD) at the next step, equal to a batch model built on the same
// points, and the loop of learn + step does not allocate.
#include "support/eigen_no_malloc.hpp"  // first: before any Eigen header
// clang-format off
#include <gtest/gtest.h>
// clang-format on

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "gpmpc/autodiff.hpp"
#include "gpmpc/gp/online.hpp"
#include "gpmpc/gp/training.hpp"
#include "gpmpc/model/propagation.hpp"
#include "gpmpc/model/transition_learner.hpp"
#include "gpmpc/mpc/lpv_mpc.hpp"
#include "support/allocation_counter.hpp"
#include "support/no_allocation_scope.hpp"
#include "support/random_models.hpp"

namespace gpmpc {
namespace {

constexpr double relative_tol = 1e-10;
constexpr Index horizon = 12;

// |a − b| ≤ 1e-10 · max(‖b‖max, 1) entrywise.
template <typename A, typename B>
::testing::AssertionResult relatively_near(const Eigen::MatrixBase<A>& a,
                                           const Eigen::MatrixBase<B>& b) {
  const double size = std::max(b.cwiseAbs().maxCoeff(), 1.0);
  const std::string mismatch = test::eigen_mismatch(a, b, relative_tol * size);
  if (mismatch.empty()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << mismatch;
}

// Van der Pol (explicit Euler) whose f misses a term Bd·g(x2, u) with two outputs; the GP
// starts from a few random points per output.
struct LearningVanDerPol {
  static constexpr double ts = 0.05;
  NominalDynamics nominal{2, 1, [](const auto& x, const auto& u, auto& xn) {
                            xn[0] = x[0] + ts * x[1];
                            xn[1] = x[1] + ts * ((1.0 - x[0] * x[0]) * x[1] - x[0] + u[0]);
                          }};
  MatrixXd bd = (MatrixXd(2, 2) << 0.0, 0.02, 0.05, 0.03).finished();
  MatrixXd selection = (MatrixXd(2, 3) << 0, 1, 0, 0, 0, 1).finished();  // w̃ = (x2, u)
  std::shared_ptr<GpModel> gp;
  GpSystem system;
  MpcProblem problem;
  MatrixXd reference = MatrixXd::Zero(2, horizon);
  VectorXd prediction = VectorXd::Zero(2);  // scratch of the plant

  explicit LearningVanDerPol(Index capacity)
      : gp(make_gp(capacity)),
        system(make_system(nominal, gp, bd, selection)),
        problem(system, horizon) {
    configure(problem);
    reference.row(0).setConstant(0.4);
  }

  static std::shared_ptr<GpModel> make_gp(Index capacity) {
    std::mt19937_64 rng(21);
    auto gp = std::make_shared<GpModel>(test::random_gp_model(rng, 2, {3, 2}));
    if (capacity > 0) gp->reserve(capacity);
    return gp;
  }
  static GpSystem make_system(const NominalDynamics& f, std::shared_ptr<const GpModel> gp,
                              const MatrixXd& bd, const MatrixXd& s) {
    GpSystem sys(f, std::move(gp), bd, s);
    sys.set_feedback_gain((MatrixXd(1, 2) << 0.4, 0.7).finished()).set_gp_noise(Noise::include);
    return sys;
  }
  static void configure(MpcProblem& problem) {
    problem.set_weights(MatrixXd::Identity(2, 2) * 10.0, MatrixXd::Identity(1, 1) * 0.1);
    problem.set_input_constraints(
        Polytope::box(VectorXd::Constant(1, -3), VectorXd::Constant(1, 3)), 0.95);
    problem.set_state_constraints(
        Polytope::box(VectorXd::Constant(2, -3), VectorXd::Constant(2, 3)), 0.9);
  }

  // The plant: x⁺ = f(x, u) + Bd·g(x2, u), g the term f misses. Does not allocate.
  void plant(const VectorXd& x, const VectorXd& u, VectorXd& next) {
    nominal.evaluate(x, u, prediction);
    const double g0 = -0.8 * std::tanh(x[1] / 0.3) - 0.2 * x[1];
    const double g1 = 0.5 * std::sin(x[1] + 0.5 * u[0]);
    next = prediction + bd.col(0) * g0 + bd.col(1) * g1;
  }
};

// The batch GP on the points of `online`: every output refactorised from scratch.
std::shared_ptr<const GpModel> batch_model(const OnlineGpModel& online) {
  std::vector<GpOutput> outs;
  for (Index i = 0; i < online.output_dim(); ++i) {
    const OnlineGpOutput& o = online.output(i);
    outs.emplace_back(o.hyperparameters(), RowMatrixX<double>(o.inputs()), VectorXd(o.targets()),
                      o.scaling());
  }
  return std::make_shared<const GpModel>(std::move(outs));
}

template <typename Scalar>
VectorX<Scalar> with_unit_derivatives(const VectorXd& v, Index offset, Index total) {
  VectorX<Scalar> out(v.size());
  for (Index k = 0; k < v.size(); ++k) {
    out[k] = Scalar(v[k]);
    out[k].derivatives().setZero(total);
    out[k].derivatives()[offset + k] = 1;
  }
  return out;
}

// After 40 controlled steps with adds, removes and copies into the system's model between
// them, the controller's prediction (its own propagator, built before any update) and an AD
// stage propagator built before the updates equal those of a batch GpSystem on the same points.
TEST(OnlineLoop, ControllerPropagationAfterUpdatesEqualsBatchSystem) {
  LearningVanDerPol setup(/*capacity=*/16);
  const GpModel start_model = *setup.gp;
  OnlineSettings online_settings;
  online_settings.capacity = 16;
  OnlineGpModel online(*setup.gp, online_settings);
  LpvMpc lpv(setup.problem);
  PropagatorTpl<Jet> stage_ad(setup.system, 1);
  ResidualMap map(setup.system);
  VectorXd x = (VectorXd(2) << 0.5, -0.3).finished(), next(2), w(2), z(2);
  for (int k = 0; k < 40; ++k) {
    const LpvResult& r = lpv.step(x, setup.reference);
    ASSERT_TRUE(r.status == LpvStatus::converged || r.status == LpvStatus::not_converged)
        << to_string(r.status) << " at step " << k;
    setup.plant(x, r.input, next);
    ASSERT_TRUE(map.sample(x, r.input, next, w, z));
    for (Index i = 0; i < 2; ++i) {
      OnlineGpOutput& o = online.output(i);
      if (o.size() == o.capacity() || (k % 7 == 6 && o.size() > 1)) {
        ASSERT_EQ(o.remove(k % o.size()), OnlineStatus::success);
      }
      const OnlineStatus added = o.add(w, z[i]);
      ASSERT_TRUE(added == OnlineStatus::success || added == OnlineStatus::not_positive_definite);
    }
    ASSERT_EQ(online.copy_to(*setup.gp), OnlineStatus::success);
    x = next;
  }
  EXPECT_EQ(setup.gp->output(0).size(), online.output(0).size());
  EXPECT_GT(setup.gp->output(0).size(), 3);

  const LpvResult& r = lpv.step(x, setup.reference);
  ASSERT_TRUE(r.status == LpvStatus::converged || r.status == LpvStatus::not_converged);
  const auto batch = batch_model(online);
  const GpSystem batch_system =
      LearningVanDerPol::make_system(setup.nominal, batch, setup.bd, setup.selection);
  Propagator batch_propagator(batch_system, horizon);
  Trajectory expected = batch_propagator.make_trajectory();
  ASSERT_EQ(batch_propagator.propagate(lpv.settings().method, x, r.plan, expected),
            PropagationStatus::success);
  const Trajectory& actual = lpv.prediction();
  ASSERT_EQ(actual.status, PropagationStatus::success);
  for (std::size_t i = 0; i <= std::size_t(horizon); ++i) {
    ASSERT_TRUE(relatively_near(actual.state_mean[i], expected.state_mean[i])) << "stage " << i;
    ASSERT_TRUE(relatively_near(actual.state_cov[i], expected.state_cov[i])) << "stage " << i;
  }

  // The same plan under the starting model differs: the updates did reach the controller.
  const GpSystem start_system = LearningVanDerPol::make_system(
      setup.nominal, std::make_shared<const GpModel>(start_model), setup.bd, setup.selection);
  Propagator start_propagator(start_system, horizon);
  Trajectory unchanged = start_propagator.make_trajectory();
  ASSERT_EQ(start_propagator.propagate(lpv.settings().method, x, r.plan, unchanged),
            PropagationStatus::success);
  EXPECT_GT((unchanged.state_cov.back() - expected.state_cov.back()).norm(), 1e-6);

  // One AD stage (the NMPC's derivatives): values and derivatives in (μx, μu).
  PropagatorTpl<Jet> batch_ad(batch_system, 1);
  const VectorX<Jet> mean = with_unit_derivatives<Jet>(x, 0, 3);
  const VectorX<Jet> input = with_unit_derivatives<Jet>(r.plan.col(0), 2, 3);
  const MatrixX<Jet> cov = (0.01 * MatrixXd::Identity(2, 2)).cast<Jet>();
  auto stage_a = stage_ad.make_stage(), stage_b = batch_ad.make_stage();
  VectorX<Jet> mean_a(2), mean_b(2);
  MatrixX<Jet> cov_a(2, 2), cov_b(2, 2);
  for (MomentMethod method : {MomentMethod::taylor, MomentMethod::exact}) {
    ASSERT_EQ(stage_ad.step(method, mean, cov, input, stage_a, mean_a, cov_a),
              PropagationStatus::success);
    ASSERT_EQ(batch_ad.step(method, mean, cov, input, stage_b, mean_b, cov_b),
              PropagationStatus::success);
    for (Index d = 0; d < 2; ++d) {
      ASSERT_NEAR(mean_a[d].value(), mean_b[d].value(),
                  relative_tol * std::max(1.0, std::abs(mean_b[d].value())));
      ASSERT_TRUE(relatively_near(mean_a[d].derivatives(), mean_b[d].derivatives()));
      for (Index e = 0; e < 2; ++e) {
        ASSERT_NEAR(cov_a(d, e).value(), cov_b(d, e).value(), relative_tol);
        ASSERT_TRUE(relatively_near(cov_a(d, e).derivatives(), cov_b(d, e).derivatives()));
      }
    }
  }
}

using test::NoAllocationScope;

// learn() (sample, offer: add and, on a full budget, remove; copy into the model) and the next
// LPV-MPC step (whose evaluator then refreshes what it precomputed) make no allocation; so do
// OnlineGpOutput::add, copy_to and the step directly.
TEST(OnlineLoop, LearnAndStepDoNotAllocate) {
  for (int max_iterations : {1, 10}) {
    LearningVanDerPol setup(/*capacity=*/0);
    BudgetSettings budget;
    budget.budget = 8;  // reached within the run: evictions happen
    budget.variance_threshold = 0.001;
    TransitionLearner learner(*setup.gp, setup.system, budget);
    LpvSettings settings;
    settings.max_iterations = max_iterations;
    LpvMpc lpv(setup.problem, settings);
    VectorXd x = (VectorXd(2) << 0.5, -0.3).finished(), next(2);
    VectorXd u = lpv.step(x, setup.reference).input;  // the QP solver's setup allocates
    const auto revision = setup.gp->revision();
    long admitted = 0;
    for (int k = 0; k < 30; ++k) {
      setup.plant(x, u, next);
      long allocations = 0;
      LpvStatus status = LpvStatus::invalid_input;
      {
        NoAllocationScope scope;
        const std::vector<SampleStatus>& s = learner.learn(x, u, next);
        admitted += std::count(s.begin(), s.end(), SampleStatus::admitted);
        const LpvResult& r = lpv.step(next, setup.reference);
        status = r.status;
        u = r.input;
        allocations = scope.stop();
      }
      ASSERT_EQ(allocations, 0) << "step " << k << ", max_iterations " << max_iterations;
      ASSERT_TRUE(status == LpvStatus::converged || status == LpvStatus::not_converged)
          << to_string(status);
      x = next;
    }
    EXPECT_GT(admitted, 8);
    EXPECT_GT(learner.output(0).counters().evicted + learner.output(1).counters().evicted, 0);
    EXPECT_GT(setup.gp->revision(), revision);

    // The direct path: OnlineGpOutput::add, copy_to, step.
    OnlineSettings online_settings;
    online_settings.capacity = 8;
    OnlineGpOutput direct(setup.gp->output(0), online_settings);
    if (direct.size() == direct.capacity()) direct.remove(0);
    std::mt19937_64 rng(3);
    const VectorXd w = test::random_vector(rng, 2, 2.0);
    long allocations = 0;
    {
      NoAllocationScope scope;
      ASSERT_EQ(direct.add(w, 0.3), OnlineStatus::success);
      ASSERT_EQ(direct.copy_to(*setup.gp, 0), OnlineStatus::success);
      lpv.step(x, setup.reference);
      allocations = scope.stop();
    }
    EXPECT_EQ(allocations, 0);
  }
}

// copy_to refuses a model output without the room for the dictionary and leaves it unchanged.
TEST(OnlineLoop, CopyIntoAModelWithoutCapacityIsRefused) {
  std::mt19937_64 rng(5);
  GpModel model = test::random_gp_model(rng, 2, {2});
  OnlineSettings settings;
  settings.capacity = 6;
  OnlineGpOutput online(model.output(0), settings);
  ASSERT_EQ(online.add(test::random_vector(rng, 2, 1.0), 0.1), OnlineStatus::success);
  const auto revision = model.revision();
  EXPECT_EQ(online.copy_to(model, 0), OnlineStatus::dictionary_full);
  EXPECT_EQ(online.copy_to(model, 1), OnlineStatus::index_out_of_range);
  EXPECT_EQ(model.revision(), revision);
  EXPECT_EQ(model.output(0).size(), 2);
  model.reserve(6);
  EXPECT_EQ(online.copy_to(model, 0), OnlineStatus::success);
  EXPECT_EQ(model.output(0).size(), 3);
  EXPECT_GT(model.revision(), revision);
}

// The learner takes its samples through the residual map of offline fitting.
TEST(OnlineLoop, LearnerSamplesAreThoseOfOfflineFitting) {
  LearningVanDerPol setup(0);
  TransitionLearner learner(*setup.gp, setup.system, BudgetSettings{});
  const VectorXd x = (VectorXd(2) << 0.3, -0.2).finished(), u = VectorXd::Constant(1, 0.4);
  VectorXd next(2);
  setup.plant(x, u, next);
  learner.learn(x, u, next);
  MatrixXd states(2, 2), inputs(1, 1);
  states << x, next;
  inputs << u;
  const ResidualData data =
      residual_training_data(setup.nominal, setup.bd, setup.selection, states, inputs);
  EXPECT_EQ(learner.last_gp_input(), data.inputs.row(0).transpose());
  EXPECT_EQ(learner.last_target(), data.targets.row(0).transpose());
  // A NaN transition is rejected and counted by every output.
  const VectorXd bad = VectorXd::Constant(2, std::nan(""));
  for (SampleStatus s : learner.learn(x, u, bad)) EXPECT_EQ(s, SampleStatus::not_finite);
  EXPECT_EQ(learner.output(0).counters().not_finite, 1);
  EXPECT_EQ(learner.output(1).counters().not_finite, 1);
  EXPECT_THROW(TransitionLearner(*LearningVanDerPol::make_gp(0), setup.system, BudgetSettings{}),
               std::invalid_argument);
}

// Transitions of the plant from random states and inputs (|x| ≤ 2, |u| ≤ 2).
struct Transition {
  VectorXd state, input, next;
};
std::vector<Transition> random_transitions(LearningVanDerPol& setup, int count,
                                           std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<Transition> out;
  for (int k = 0; k < count; ++k) {
    Transition t{test::random_vector(rng, 2, 2.0), test::random_vector(rng, 1, 2.0), VectorXd(2)};
    setup.plant(t.state, t.input, t.next);
    out.push_back(std::move(t));
  }
  return out;
}

// The model outputs' dictionaries, factorisations and hyperparameters are bitwise equal.
void expect_same_model(const GpModel& a, const GpModel& b) {
  ASSERT_EQ(a.output_dim(), b.output_dim());
  for (Index i = 0; i < a.output_dim(); ++i) {
    const GpOutput &x = a.output(i), &y = b.output(i);
    ASSERT_EQ(x.size(), y.size()) << "output " << i;
    EXPECT_EQ(x.hyperparameters().lengthscales, y.hyperparameters().lengthscales);
    EXPECT_EQ(x.hyperparameters().signal_std, y.hyperparameters().signal_std);
    EXPECT_EQ(x.hyperparameters().noise_std, y.hyperparameters().noise_std);
    EXPECT_EQ(x.inputs(), y.inputs()) << "output " << i;
    EXPECT_EQ(x.beta(), y.beta()) << "output " << i;
    EXPECT_EQ(x.cholesky_lower(), y.cholesky_lower()) << "output " << i;
  }
}

// A re-training job trains each output's hyperparameters on the window of recent transitions
// (in the output's normalised units) and re-factorises the dictionary it had when the job
// started; the swap re-offers what arrived meanwhile and writes the model without allocating.
// Checked against the same training called directly on a window kept by the test, against a
// batch GP on the model's final points, and by the likelihood, which must not decrease.
TEST(OnlineLoop, RetrainingSwapsInHyperparametersTrainedOnTheWindow) {
  LearningVanDerPol setup(0);
  BudgetSettings budget;
  budget.budget = 30;
  budget.outlier_threshold = std::numeric_limits<double>::infinity();  // every sample trusted
  RetrainingSettings retraining;
  retraining.period = 25;
  retraining.window = 40;
  TransitionLearner learner(*setup.gp, setup.system, budget, retraining);
  const std::vector<GpOutput> initial = {setup.gp->output(0), setup.gp->output(1)};
  const std::vector<Transition> stream = random_transitions(setup, 26, 9);

  RowMatrixX<double> window(25, 2);
  MatrixXd window_targets(25, 2);
  for (int k = 0; k < 25; ++k) {
    learner.learn(stream[k].state, stream[k].input, stream[k].next);
    window.row(k) = learner.last_gp_input().transpose();
    window_targets.row(k) = learner.last_target().transpose();
  }
  ASSERT_EQ(learner.retraining().started, 1);
  // What each output had when the job started, and the job's expected result.
  std::vector<BudgetedGpOutput> expected;
  for (Index i = 0; i < 2; ++i) {
    const OnlineGpOutput& at_start = learner.output(i).output();
    const OutputScaling& scaling = at_start.scaling();
    const VectorXd targets =
        (window_targets.col(i).array() - scaling.prior_mean) / scaling.output_scale;
    const TrainingResult trained = train_hyperparameters(window, targets, retraining.training);
    EXPECT_GE(trained.log_marginal_likelihood,
              log_marginal_likelihood(window, targets, initial[i].hyperparameters()) - 1e-9)
        << "output " << i;
    expected.emplace_back(GpOutput(trained.hyperparameters, RowMatrixX<double>(at_start.inputs()),
                                   VectorXd(at_start.targets()), scaling),
                          budget);
  }

  learner.wait_for_retraining();
  const auto revision = setup.gp->revision();
  long allocations = 0;
  {
    NoAllocationScope scope;
    learner.learn(stream[25].state, stream[25].input, stream[25].next);  // swaps the job in
    allocations = scope.stop();
  }
  EXPECT_EQ(allocations, 0);
  EXPECT_EQ(learner.retraining().swapped, 1);
  EXPECT_EQ(learner.retraining().reoffered, 1);
  EXPECT_EQ(learner.retraining().failed, 0);
  EXPECT_GT(setup.gp->revision(), revision);
  EXPECT_EQ(learner.output(0).counters().offered, 26);  // a re-offer is not an offer

  std::mt19937_64 rng(4);
  for (Index i = 0; i < 2; ++i) {
    expected[std::size_t(i)].offer(learner.last_gp_input(), learner.last_target()[i]);
    const GpOutput& got = setup.gp->output(i);
    const OnlineGpOutput& want = expected[std::size_t(i)].output();
    EXPECT_EQ(got.hyperparameters().lengthscales, want.hyperparameters().lengthscales);
    EXPECT_EQ(got.hyperparameters().signal_std, want.hyperparameters().signal_std);
    EXPECT_EQ(got.hyperparameters().noise_std, want.hyperparameters().noise_std);
    EXPECT_NE(got.hyperparameters().signal_std, initial[i].hyperparameters().signal_std);
    const GpOutput batch(got.hyperparameters(), RowMatrixX<double>(got.inputs()),
                         VectorXd(got.targets()), got.scaling());
    ASSERT_EQ(got.size(), want.size());
    for (int t = 0; t < 20; ++t) {
      const VectorXd w = test::random_vector(rng, 2, 2.5);
      const double mean = batch.mean(w), variance = batch.variance(w);
      EXPECT_NEAR(got.mean(w), mean, relative_tol * std::max(1.0, std::abs(mean)));
      EXPECT_NEAR(want.mean(w), mean, relative_tol * std::max(1.0, std::abs(mean)));
      EXPECT_NEAR(got.variance(w), variance, relative_tol);
    }
  }
}

// A job that fails (the trainer throws, or training refuses the window) leaves the model
// exactly as a learner without re-training leaves it, and says why.
TEST(OnlineLoop, RetrainingThatFailsKeepsTheModelAndSaysWhy) {
  for (bool degenerate_window : {false, true}) {
    LearningVanDerPol setup(0), plain(0);
    RetrainingSettings retraining;
    retraining.period = 10;
    retraining.window = 10;
    if (!degenerate_window)
      retraining.trainer = [](const auto&, const auto&) -> TrainingResult {
        throw std::runtime_error("no optimum");
      };
    TransitionLearner learner(*setup.gp, setup.system, BudgetSettings{}, retraining);
    TransitionLearner reference(*plain.gp, plain.system, BudgetSettings{});
    std::vector<Transition> stream = random_transitions(setup, 11, 12);
    if (degenerate_window)  // one transition, measured over and over: one distinct input
      for (Transition& t : stream) t = stream[0];
    for (int k = 0; k < 10; ++k) {
      learner.learn(stream[k].state, stream[k].input, stream[k].next);
      reference.learn(stream[k].state, stream[k].input, stream[k].next);
    }
    ASSERT_EQ(learner.retraining().started, 1);
    learner.wait_for_retraining();
    learner.learn(stream[10].state, stream[10].input, stream[10].next);
    reference.learn(stream[10].state, stream[10].input, stream[10].next);
    EXPECT_EQ(learner.retraining().failed, 1);
    EXPECT_EQ(learner.retraining().swapped, 0);
    const std::string why = degenerate_window ? "needed" : "output 0: no optimum";
    EXPECT_NE(learner.retraining_failure().find(why), std::string::npos)
        << learner.retraining_failure();
    expect_same_model(*setup.gp, *plain.gp);
  }
}

// A job during which more transitions arrive than the window holds cannot re-offer them all:
// it is discarded and the model is what a learner without re-training has; the next job,
// started at once, is swapped in. The trainer waits for the test, so the order is fixed; while
// it waits, learn(), the start of the job included, makes no allocation.
TEST(OnlineLoop, RetrainingOutrunByTheStreamIsDiscarded) {
  LearningVanDerPol setup(0), plain(0);
  std::atomic<bool> release{false};
  RetrainingSettings retraining;
  retraining.period = 10;
  retraining.window = 10;
  retraining.trainer = [&release, training = retraining.training](const auto& inputs,
                                                                  const auto& targets) {
    while (!release.load()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    return train_hyperparameters(inputs, targets, training);
  };
  TransitionLearner learner(*setup.gp, setup.system, BudgetSettings{}, retraining);
  TransitionLearner reference(*plain.gp, plain.system, BudgetSettings{});
  const std::vector<Transition> stream = random_transitions(setup, 23, 13);
  for (int k = 0; k < 21; ++k) {  // the job starts at the 10th; 11 more arrive during it
    NoAllocationScope scope;      // the worker waits in the trainer: only learn() counts
    learner.learn(stream[k].state, stream[k].input, stream[k].next);
    ASSERT_EQ(scope.stop(), 0) << "learn() " << k + 1 << " allocated";
    reference.learn(stream[k].state, stream[k].input, stream[k].next);
  }
  EXPECT_EQ(learner.retraining().started, 1);
  release = true;
  learner.wait_for_retraining();
  learner.learn(stream[21].state, stream[21].input, stream[21].next);
  reference.learn(stream[21].state, stream[21].input, stream[21].next);
  EXPECT_EQ(learner.retraining().discarded, 1);
  EXPECT_EQ(learner.retraining().swapped, 0);
  EXPECT_EQ(learner.retraining().started, 2);
  expect_same_model(*setup.gp, *plain.gp);
  learner.wait_for_retraining();
  learner.learn(stream[22].state, stream[22].input, stream[22].next);
  EXPECT_EQ(learner.retraining().swapped, 1);
  EXPECT_EQ(learner.retraining().reoffered, 1);
}

// Setup-time misuse names the setting.
TEST(OnlineLoop, RetrainingSettingsAreChecked) {
  LearningVanDerPol setup(0);
  RetrainingSettings bad;
  bad.period = 5;
  bad.window = 1;
  try {
    TransitionLearner learner(*setup.gp, setup.system, BudgetSettings{}, bad);
    FAIL() << "a window of 1 was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("RetrainingSettings::window"), std::string::npos);
  }
  bad.period = -1;
  EXPECT_THROW(TransitionLearner(*setup.gp, setup.system, BudgetSettings{}, bad),
               std::invalid_argument);
}

}  // namespace
}  // namespace gpmpc

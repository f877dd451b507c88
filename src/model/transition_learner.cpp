#include "gpmpc/model/transition_learner.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <limits>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>

#include "gpmpc/gp/fit.hpp"

#ifdef __linux__
#include <sys/resource.h>
#include <unistd.h>
#endif

namespace gpmpc {

namespace detail {

namespace {
/// The fewest transitions a re-training job can train on.
Index fewest_training_points(const RetrainingSettings& s) {
  return std::max<Index>(2, s.training.min_points);
}
}  // namespace

/// The background half of TransitionLearner's re-training. The learner's thread owns every
/// buffer while the job state is idle, finished or failed; the worker thread owns the job's
/// buffers (the snapshots, the fresh outputs, the message) while it is running. The state is
/// the only variable both threads touch: the handover is a release store and an acquire load
/// of it. The learner's thread never waits for the worker, not even for a mutex: it notifies
/// without one, and the worker, which could miss that notification, also checks the state
/// every few milliseconds.
class RetrainingWorker {
 public:
  RetrainingWorker(const std::vector<BudgetedGpOutput>& outputs, Index gp_input_dim,
                   const BudgetSettings& budget, const RetrainingSettings& settings)
      : settings_(settings), budget_(budget) {
    const Index nz = static_cast<Index>(outputs.size()), w = settings.window;
    window_inputs_.setZero(w, gp_input_dim);
    window_targets_.setZero(w, nz);
    window_trusted_.setZero(w, nz);
    for (const BudgetedGpOutput& output : outputs) {
      snapshots_.push_back({RowMatrixX<double>::Zero(budget.budget, gp_input_dim),
                            VectorXd::Zero(budget.budget), 0,
                            RowMatrixX<double>::Zero(w, gp_input_dim), VectorXd::Zero(w), 0,
                            output.output().scaling()});
    }
    fresh_.resize(outputs.size());
    failure_.reserve(256);
    thread_ = std::thread([this] { run(); });
  }

  ~RetrainingWorker() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_one();
    thread_.join();
  }

  RetrainingWorker(const RetrainingWorker&) = delete;
  RetrainingWorker& operator=(const RetrainingWorker&) = delete;

  /// Appends a transition's sample (w̃, z) to the window of recent data; `trusted(i)` says
  /// whether output i may train on it (it did not call it an outlier).
  template <typename Trusted>
  void record(const VectorXd& gp_input, const VectorXd& target, const Trusted& trusted) {
    const Index row = recorded_ % settings_.window;
    window_inputs_.row(row) = gp_input.transpose();
    window_targets_.row(row) = target.transpose();
    for (Index i = 0; i < window_trusted_.cols(); ++i) window_trusted_(row, i) = trusted(i);
    ++recorded_;
  }

  /// After each learn(): swaps a finished job in, or takes a failed one's message, then starts
  /// the next job when it is due.
  void poll(std::vector<BudgetedGpOutput>& outputs, GpModel& model, RetrainingCounters& counters,
            std::string& failure) {
    ++since_start_;
    const State state = state_.load(std::memory_order_acquire);
    if (state == State::running) return;
    if (state == State::finished) swap_in(outputs, model, counters);
    if (state == State::failed) {
      ++counters.failed;
      failure.swap(failure_);
    }
    state_.store(State::idle, std::memory_order_relaxed);
    if (since_start_ >= settings_.period && window_size() >= fewest_training_points(settings_))
      start(outputs, counters);
  }

  void wait() const {
    while (state_.load(std::memory_order_acquire) == State::running)
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }

 private:
  enum class State { idle, running, finished, failed };

  // One output's job: its dictionary when the job started, and the window's samples it
  // trusts, in its normalised units (its scaling stays fixed).
  struct Snapshot {
    RowMatrixX<double> inputs;  // budget × D, the first `size` rows used
    VectorXd targets;           // budget
    Index size = 0;
    RowMatrixX<double> window_inputs;  // window × D, the first `window_size` rows used
    VectorXd window_targets;           // window
    Index window_size = 0;
    OutputScaling scaling;
  };

  Index window_size() const { return std::min<Index>(recorded_, settings_.window); }

  // Copies every output's dictionary and trusted window samples (oldest first) into the
  // job's buffers and hands them to the worker.
  void start(const std::vector<BudgetedGpOutput>& outputs, RetrainingCounters& counters) {
    const Index n = window_size(), w = settings_.window, first = recorded_ - n;
    for (std::size_t i = 0; i < outputs.size(); ++i) {
      const OnlineGpOutput& output = outputs[i].output();
      Snapshot& snapshot = snapshots_[i];
      snapshot.size = output.size();
      snapshot.inputs.topRows(snapshot.size) = output.inputs();
      snapshot.targets.head(snapshot.size) = output.targets();
      const double mean = snapshot.scaling.prior_mean, scale = snapshot.scaling.output_scale;
      const Index column = static_cast<Index>(i);
      snapshot.window_size = 0;
      for (Index j = 0; j < n; ++j) {
        const Index row = (first + j) % w;
        if (window_trusted_(row, column) == 0) continue;
        snapshot.window_inputs.row(snapshot.window_size) = window_inputs_.row(row);
        snapshot.window_targets[snapshot.window_size] =
            (window_targets_(row, column) - mean) / scale;
        ++snapshot.window_size;
      }
    }
    job_recorded_ = recorded_;
    since_start_ = 0;
    ++counters.started;
    state_.store(State::running, std::memory_order_release);
    wake_.notify_one();
  }

  // The fresh outputs take over; the transitions recorded since the job started, which the old
  // outputs were offered, are offered to the new ones; the model is written.
  void swap_in(std::vector<BudgetedGpOutput>& outputs, GpModel& model,
               RetrainingCounters& counters) {
    const Index missed = recorded_ - job_recorded_;
    if (missed > settings_.window) {  // overwritten in the window: cannot be re-offered
      ++counters.discarded;
      return;
    }
    for (std::size_t i = 0; i < outputs.size(); ++i) outputs[i].swap_output(*fresh_[i]);
    for (Index j = job_recorded_; j < recorded_; ++j) {
      const Index row = j % settings_.window;
      for (std::size_t i = 0; i < outputs.size(); ++i)
        outputs[i].reoffer(window_inputs_.row(row).transpose(),
                           window_targets_(row, static_cast<Index>(i)));
      ++counters.reoffered;
    }
    for (std::size_t i = 0; i < outputs.size(); ++i)
      outputs[i].output().copy_to(model, static_cast<Index>(i));
    ++counters.swapped;
  }

  void run() {
#ifdef __linux__
    // The lowest priority: on a machine with fewer free cores than threads the worker yields
    // to the control loop instead of preempting it (on Linux, nice applies per thread).
    setpriority(PRIO_PROCESS, static_cast<id_t>(gettid()), 19);
#endif
    for (;;) {
      std::unique_lock<std::mutex> lock(mutex_);
      // The learner notifies without the mutex, so a notification can come between the check
      // and the wait: the timeout bounds what that costs.
      while (!stop_ && state_.load(std::memory_order_acquire) != State::running)
        wake_.wait_for(lock, std::chrono::milliseconds(5));
      if (stop_) return;
      lock.unlock();
      const bool trained = train();
      state_.store(trained ? State::finished : State::failed, std::memory_order_release);
    }
  }

  // The worker's job (allocates freely): per output, hyperparameters on the window, the
  // snapshot's dictionary factorised under them, checked as fit_model() checks a fit.
  bool train() {
    for (std::size_t i = 0; i < snapshots_.size(); ++i) {
      const Snapshot& s = snapshots_[i];
      try {
        const auto inputs = s.window_inputs.topRows(s.window_size);
        const auto targets = s.window_targets.head(s.window_size);
        const TrainingResult trained =
            settings_.trainer ? settings_.trainer(inputs, targets)
                              : train_hyperparameters(inputs, targets, settings_.training);
        GpOutput output(trained.hyperparameters, s.inputs.topRows(s.size), s.targets.head(s.size),
                        s.scaling);
        check_prior_far_from_data(output, trained.signal_std_floor);
        fresh_[i].emplace(output, budget_);
      } catch (const std::exception& e) {
        failure_ = "output " + std::to_string(i) + ": " + e.what();
        return false;
      }
    }
    return true;
  }

  const RetrainingSettings settings_;
  const BudgetSettings budget_;
  // The learner's thread only.
  RowMatrixX<double> window_inputs_;  // window × D, a ring: row j % window holds sample j
  MatrixXd window_targets_;           // window × nz, the same rows
  MatrixXd window_trusted_;           // window × nz, 1 where the output may train on the row
  Index recorded_ = 0;                // samples appended to the window since construction
  Index since_start_ = 0;             // poll() calls since the last job started
  Index job_recorded_ = 0;            // recorded_ when the job in flight started
  // The job's, handed over with the state.
  std::vector<Snapshot> snapshots_;
  std::vector<std::optional<BudgetedGpOutput>> fresh_;
  std::string failure_;
  // Shared.
  std::atomic<State> state_{State::idle};
  std::mutex mutex_;
  std::condition_variable wake_;
  bool stop_ = false;  // under mutex_
  std::thread thread_;
};

}  // namespace detail

namespace {

GpModel& checked(GpModel& model, const GpSystem& system) {
  if (!system.has_gp() || &system.gp() != &model)
    throw std::invalid_argument(
        "TransitionLearner: the model must be the system's GP (the object behind "
        "system.gp()), so that what is learned reaches the system's controllers");
  return model;
}

void validate(const RetrainingSettings& s) {
  if (s.period < 0) throw std::invalid_argument("RetrainingSettings::period must be >= 0");
  const Index least = detail::fewest_training_points(s);
  if (s.period > 0 && s.window < least)
    throw std::invalid_argument("RetrainingSettings::window is " + std::to_string(s.window) +
                                " but training needs at least " + std::to_string(least) +
                                " points");
}

}  // namespace

TransitionLearner::TransitionLearner(GpModel& model, const GpSystem& system,
                                     const BudgetSettings& settings,
                                     const RetrainingSettings& retraining)
    : model_(&checked(model, system)), map_(system) {
  validate(retraining);
  model.reserve(settings.budget);
  outputs_.reserve(static_cast<std::size_t>(model.output_dim()));
  for (Index i = 0; i < model.output_dim(); ++i) {
    try {
      outputs_.emplace_back(model.output(i), settings);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("output " + std::to_string(i) + ": " + e.what());
    }
  }
  statuses_.assign(outputs_.size(), SampleStatus::not_informative);
  gp_input_.setZero(map_.gp_input_dim());
  target_.setZero(map_.gp_output_dim());
  retraining_failure_.reserve(256);
  if (retraining.period > 0)
    retraining_ = std::make_unique<detail::RetrainingWorker>(outputs_, map_.gp_input_dim(),
                                                             settings, retraining);
}

TransitionLearner::~TransitionLearner() = default;
TransitionLearner::TransitionLearner(TransitionLearner&&) noexcept = default;
TransitionLearner& TransitionLearner::operator=(TransitionLearner&&) noexcept = default;

const std::vector<SampleStatus>& TransitionLearner::learn(
    const Eigen::Ref<const VectorXd>& state, const Eigen::Ref<const VectorXd>& input,
    const Eigen::Ref<const VectorXd>& next_state) {
  if (!map_.sample(state, input, next_state, gp_input_, target_))
    target_.setConstant(std::numeric_limits<double>::quiet_NaN());
  for (std::size_t i = 0; i < outputs_.size(); ++i) {
    statuses_[i] = outputs_[i].offer(gp_input_, target_[static_cast<Index>(i)]);
    if (statuses_[i] == SampleStatus::admitted)
      outputs_[i].output().copy_to(*model_, static_cast<Index>(i));
  }
  if (retraining_) {
    // Every finite sample is re-offered after a swap; an output trains only on those it did
    // not call an outlier (a measurement fault must not shape the kernel either).
    if (gp_input_.allFinite() && target_.allFinite())
      retraining_->record(gp_input_, target_, [this](Index i) {
        return statuses_[static_cast<std::size_t>(i)] != SampleStatus::outlier;
      });
    retraining_->poll(outputs_, *model_, retraining_counters_, retraining_failure_);
  }
  return statuses_;
}

void TransitionLearner::wait_for_retraining() const {
  if (retraining_) retraining_->wait();
}

}  // namespace gpmpc

#include "estimation/online.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>

#include "core/config.hpp"

namespace tomo {
namespace {

[[noreturn]] void fail(const std::string& what) {
  throw std::invalid_argument("online estimator: " + what);
}

}  // namespace

template <class T>
OnlineEstimator<T>::OnlineEstimator(Reconstructor<T>& rec, const OnlineEstimatorOptions& o)
    : rec_(rec), o_(o), g_(rec.geometry()) {
  if (o_.feed_every < 1 || o_.feed_every > 1'000'000)
    fail("feed_every = " + std::to_string(o_.feed_every) + ": expected 1 to 1000000");
  if (o_.ring_frames < 2 || o_.ring_frames > 100'000)
    fail("ring_frames = " + std::to_string(o_.ring_frames) + ": expected 2 to 100000");
  feed_rate_hz_ = g_.frame_rate_hz() / o_.feed_every;
  if (o_.delays_s.empty()) fail("no delays_s: expected at least one");
  for (std::size_t i = 0; i < o_.delays_s.size(); ++i) {
    const double f = o_.delays_s[i] * feed_rate_hz_;
    if (!std::isfinite(f) || f < 0.5 || f > 1e6)
      fail("delays_s[" + std::to_string(i) + "] = " + format_number(o_.delays_s[i]) +
           " s: expected at least one fed frame (" + format_number(1.0 / feed_rate_hz_) + " s)");
    const int rounded = int(std::lround(f));
    if (!delays_frames_.empty() && rounded <= delays_frames_.back())
      fail("delays_s[" + std::to_string(i) + "] = " + format_number(o_.delays_s[i]) +
           " s: expected ascending delays at least one fed frame apart");
    delays_frames_.push_back(rounded);
  }
  auto frames_of = [&](double s, const char* name) {
    const double f = s * feed_rate_hz_;
    if (!std::isfinite(f) || f < delays_frames_.back() + 2 || f > 1e8)
      fail(std::string(name) + " = " + format_number(s) +
           " s: expected at least the longest delay plus two fed frames (" +
           format_number((delays_frames_.back() + 2) / feed_rate_hz_) + " s)");
    return int(std::lround(f));
  };
  window_frames_ = frames_of(o_.window_s, "window_s");
  if (o_.profile) profile_frames_ = frames_of(o_.profile_window_s, "profile_window_s");
  for (const Layer& l : g_.layers()) {
    altitudes_.push_back(l.altitude_m);
    model_x_.push_back(l.wind_x_ms);
    model_y_.push_back(l.wind_y_ms);
  }
  wind_ = std::make_unique<wind::LayerWindEstimator>(g_, delays_frames_, feed_rate_hz_);
  if (o_.profile) {
    slodar::Options so;
    so.remove_mean = false;  // an RTC's slopes are about its reference: no static part
    slodar_ = std::make_unique<slodar::Slodar>(g_, so);
  }
  ring_.resize(std::size_t(o_.ring_frames));
  for (Slot& s : ring_) {
    s.layers.resize(g_.n_unknowns());
    if (o_.profile) s.slopes.resize(g_.n_slopes());
  }
  published_.wind_x_ms = model_x_;
  published_.wind_y_ms = model_y_;
  published_.reliable.assign(altitudes_.size(), false);
  thread_ = std::thread([this] { run(); });
}

template <class T>
OnlineEstimator<T>::~OnlineEstimator() {
  stop_.store(true, std::memory_order_release);
  if (thread_.joinable()) thread_.join();
}

template <class T>
bool OnlineEstimator<T>::push(ConstVecView<T> slopes, std::uint64_t frame) noexcept {
  if (pushed_turn_++ % std::uint64_t(o_.feed_every) != 0) return false;
  if (o_.profile && slopes.size() != g_.n_slopes()) return false;
  const std::uint64_t head = head_.load(std::memory_order_relaxed);
  if (head - tail_.load(std::memory_order_acquire) >= ring_.size()) {
    dropped_.fetch_add(1, std::memory_order_relaxed);
    return false;
  }
  Slot& s = ring_[head % ring_.size()];
  s.layers = rec_.layers();  // same size: a copy into the slot's storage
  if (o_.profile) s.slopes = slopes.template cast<double>();
  s.frame = frame;
  head_.store(head + 1, std::memory_order_release);
  return true;
}

template <class T>
OnlineEstimate OnlineEstimator<T>::latest() const {
  std::lock_guard<std::mutex> lock(published_mutex_);
  return published_;
}

template <class T>
void OnlineEstimator<T>::run() {
  while (!stop_.load(std::memory_order_acquire)) {
    const std::uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) {
      std::this_thread::sleep_for(std::chrono::microseconds(200));
      continue;
    }
    // Nothing may escape the thread (std::terminate): a failure (memory, or a frame the
    // estimators refuse) is published as the error, the window starts again, and the thread
    // goes on.
    try {
      const Slot& s = ring_[tail % ring_.size()];
      wind_->add(s.layers);
      if (slodar_ && s.slopes.allFinite()) slodar_->add(s.slopes);
      const std::uint64_t frame = s.frame;
      tail_.store(tail + 1, std::memory_order_release);
      if (++in_window_ == window_frames_) estimate_winds(frame);
      if (slodar_ && ++in_profile_ == profile_frames_) estimate_profile(frame);
    } catch (const std::exception& e) {
      tail_.store(tail + 1, std::memory_order_release);
      in_window_ = in_profile_ = 0;
      try {
        wind_ = std::make_unique<wind::LayerWindEstimator>(g_, delays_frames_, feed_rate_hz_);
        std::lock_guard<std::mutex> lock(published_mutex_);
        published_.error = e.what();
      } catch (...) {  // out of memory again: the next frame tries again
      }
    }
  }
}

template <class T>
void OnlineEstimator<T>::estimate_winds(std::uint64_t frame) {
  const std::vector<wind::PatternVelocity::Estimate> e = wind_->estimate();
  // The next window starts from none.
  wind_ = std::make_unique<wind::LayerWindEstimator>(g_, delays_frames_, feed_rate_hz_);
  in_window_ = 0;
  std::vector<double> x = model_x_, y = model_y_;
  std::vector<bool> reliable;
  bool any = false;
  for (std::size_t l = 0; l < e.size(); ++l) {
    reliable.push_back(e[l].reliable);
    if (!e[l].reliable) continue;  // the model keeps its wind for this layer
    x[l] = e[l].vx_ms;
    y[l] = e[l].vy_ms;
    any = true;
  }
  std::string error;
  bool applied = false;
  if (o_.apply && any) {
    try {
      rec_.update_wind(x, y);
      model_x_ = x;
      model_y_ = y;
      applied = true;
    } catch (const std::exception& ex) {
      error = ex.what();
    }
  }
  std::lock_guard<std::mutex> lock(published_mutex_);
  ++published_.windows;
  published_.last_frame = frame;
  published_.wind_x_ms = x;
  published_.wind_y_ms = y;
  published_.reliable = reliable;
  published_.applied += applied ? 1 : 0;
  if (!error.empty()) published_.error = error;
}

template <class T>
void OnlineEstimator<T>::estimate_profile(std::uint64_t frame) {
  in_profile_ = 0;
  std::vector<double> fractions;
  double r0 = 0.0;
  std::string error;
  bool applied = false;
  try {
    const slodar::Profile p = slodar_->estimate(altitudes_);
    fractions = p.fraction;
    r0 = p.r0_m;
    if (o_.apply) {
      rec_.update_profile(fractions);
      applied = true;
    }
  } catch (const std::exception& ex) {
    error = ex.what();
  }
  slodar::Options so;
  so.remove_mean = false;
  slodar_ = std::make_unique<slodar::Slodar>(g_, so);
  std::lock_guard<std::mutex> lock(published_mutex_);
  (void)frame;
  if (!fractions.empty()) {
    ++published_.profiles;
    published_.cn2_fraction = fractions;
    published_.r0_m = r0;
  }
  published_.applied += applied ? 1 : 0;
  if (!error.empty()) published_.error = error;
}

template class OnlineEstimator<float>;
template class OnlineEstimator<double>;

}  // namespace tomo

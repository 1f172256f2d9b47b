// The exercise's loop pacing for C++: `#include "Frequency.hpp"`.
//     Frequency freq = Frequency();
//     while (true) { ...; freq.tick(); }
#ifndef VISUAL_ODOM_FREQUENCY_HPP_
#define VISUAL_ODOM_FREQUENCY_HPP_

#include <chrono>
#include <optional>

class Frequency {
 public:
  Frequency() = default;
  /// Sleep out the rest of the period since the previous tick (default 50 Hz); the measured
  /// loop rate goes to the viewer on /webgui/loop_rate.
  void tick(double ideal_rate = 50.0);
  /// The measured loop rate in Hz (smoothed), 0 before the second tick.
  double rate() const { return rate_hz_; }

 private:
  std::optional<std::chrono::steady_clock::time_point> last_;
  double rate_hz_ = 0.0;
};

#endif  // VISUAL_ODOM_FREQUENCY_HPP_

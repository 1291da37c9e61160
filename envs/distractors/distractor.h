// A distractor is a noise process layered on an environment: it may change the pixels after rendering
// (video background, camera jitter) and the reward-relevant reading (noisy sensor). Environment calls
// the layers in order: reset at each episode start, sensor_noise before each control step, advance
// after each control step that does not end the episode, apply to every rendered frame.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace dn::envs {

class Distractor {
 public:
  virtual ~Distractor() = default;

  virtual void reset() = 0;
  virtual void advance() = 0;
  // Transform a rendered RGB HWC frame in place.
  virtual void apply(uint8_t* rgb, int width, int height) = 0;
  // Noise in [-0.5, 0.5] that perturbs the task's sensor during the next control step (0 if none).
  virtual double sensor_noise() const { return 0.0; }

  // The true state of the noise process (for probes), with a name per entry.
  virtual std::vector<std::string> noise_state_names() const = 0;
  virtual void noise_state(double* out) const = 0;

  // Random and process state for checkpoints (append to out / read from in, advancing it).
  virtual void save_state(std::vector<uint64_t>& out) const = 0;
  virtual void load_state(const uint64_t*& in) = 0;
};

}  // namespace dn::envs

// Fixed ids of a run's random streams (architecture.md, "Randomness"): each stream's seed is
// derive_seed(root, id), with root the run's train.seed (or an evaluation's seed).
#pragma once

#include <cstdint>

namespace dn::train {

enum class RunStream : uint64_t {
  ModelInit = 1,
  Replay = 2,
  Exploration = 3,
  TrainNoise = 4,
  CollectEnv = 5,
  Eval = 7,            // the agent's stream of test episode e: derive_seed(derive_seed(seed, Eval), e)
  RegionEval = 8,
  RandomBaseline = 9,  // the random policy's actions in test episode e, likewise
};

}  // namespace dn::train

// The dn_agent handle's definition, shared by the C glue files that take a dn_agent.
#pragma once

#include <memory>
#include <vector>

#include "denoise/agent.h"
#include "train/loaded_agent.h"

struct dn_agent {
  std::unique_ptr<dn::train::LoadedAgent> impl;
  std::vector<dn::model::DecodeView> decode_views;  // the model's, kept for the names the C API lends
};

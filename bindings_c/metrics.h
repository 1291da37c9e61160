// The dn_metrics list behind the C API: name/value pairs.
#pragma once

#include <string>
#include <utility>
#include <vector>

struct dn_metrics {
  std::vector<std::pair<std::string, double>> entries;
};

// libFuzzer target: the run configuration's parsers, as a config file and as --set values reach them.
// The input is TOML text merged over a preset, then validated and resolved; each of its lines is also
// given to Config::set as a `key=value` assignment. Every input must parse or throw dn::Error.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>

#include "core/error.h"
#include "train/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    dn::train::Config c = dn::train::Config::preset("quick");
    c.merge_toml(text, "fuzz.toml");
    c.resolve_env_defaults();
    c.validate();
    (void)c.to_toml();
  } catch (const dn::Error&) {
  }
  std::istringstream lines(text);
  dn::train::Config c = dn::train::Config::preset("debug");
  for (std::string line; std::getline(lines, line);) {
    try {
      c.set(line);
    } catch (const dn::Error&) {
    }
  }
  try {
    c.validate();
  } catch (const dn::Error&) {
  }
  return 0;
}

// The status a throwing call ends with (DN_OK if it returns), and optionally its message, for tests of
// error paths in the C++ core.
#pragma once

#include <functional>
#include <string>

#include "core/error.h"

namespace dn::test {

inline int status_of(const std::function<void()>& f, std::string* message = nullptr) {
  try {
    f();
  } catch (const dn::Error& e) {
    if (message) *message = e.what();
    return e.status();
  }
  return DN_OK;
}

}  // namespace dn::test

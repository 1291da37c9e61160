// The one exception type of the library. bindings_c/ turns it into a dn_status and a message.
#pragma once

#include <stdexcept>
#include <string>

#include "denoise/status.h"

namespace dn {

class Error : public std::runtime_error {
 public:
  Error(dn_status status, const std::string& message) : std::runtime_error(message), status_(status) {}
  dn_status status() const noexcept { return status_; }

 private:
  dn_status status_;
};

[[noreturn]] inline void fail(dn_status status, const std::string& message) { throw Error(status, message); }

}  // namespace dn

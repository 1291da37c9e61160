// The exception-to-status guard that wraps every exported function, and the thread-local error slot.
#pragma once

#include <new>
#include <string>

#include "core/error.h"
#include "denoise/status.h"

namespace dn::capi {

// Record the message of a failing call for dn_last_error() on this thread.
void set_last_error(const std::string& message) noexcept;

// Run body (returning dn_status, or void meaning DN_OK) and turn any exception into a status plus a
// message. Nothing thrown inside the library can cross the C ABI.
template <typename Body>
dn_status guard(const char* function, Body&& body) noexcept {
  try {
    if constexpr (std::is_void_v<decltype(body())>) {
      body();
      return DN_OK;
    } else {
      return body();
    }
  } catch (const dn::Error& e) {
    set_last_error(std::string(function) + ": " + e.what());
    return e.status();
  } catch (const std::bad_alloc&) {
    set_last_error(std::string(function) + ": out of memory");
    return DN_ENOMEM;
  } catch (const std::exception& e) {
    set_last_error(std::string(function) + ": internal error: " + e.what());
    return DN_EINTERNAL;
  } catch (...) {
    set_last_error(std::string(function) + ": internal error: unknown exception");
    return DN_EINTERNAL;
  }
}

// Throw DN_EINVAL naming the argument when a required pointer is NULL.
inline void require(const void* pointer, const char* name) {
  if (!pointer) fail(DN_EINVAL, std::string(name) + " is NULL");
}

// A caller-owned buffer of `given` elements must hold `needed`: DN_EBUFSIZE naming it otherwise.
inline void check_buffer(size_t given, size_t needed, const char* name) {
  if (given < needed)
    fail(DN_EBUFSIZE, std::string(name) + " holds " + std::to_string(given) + ", " + std::to_string(needed) + " needed");
}

}  // namespace dn::capi

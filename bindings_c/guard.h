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

// Check a caller-set struct_size against the one size this library's struct has.
inline void check_struct_size(uint32_t given, size_t known, const char* type) {
  if (given != known)
    fail(DN_EVERSION, std::string(type) + ".struct_size is " + std::to_string(given) + ", this library knows " +
                          std::to_string(known) + " (set it to sizeof(" + type + "))");
}

// The same for a struct with fields appended since version `oldest_version` (0.1 unless told): `oldest` is
// that version's size (offsetof the first appended field). Those two sizes are accepted; false means the
// caller's struct is the older one and the appended fields take their defaults.
inline bool check_struct_size_since(uint32_t given, size_t oldest, size_t known, const char* type,
                                    const char* oldest_version = "0.1") {
  if (given == known) return true;
  if (given == oldest) return false;
  fail(DN_EVERSION, std::string(type) + ".struct_size is " + std::to_string(given) + ", this library knows " +
                        std::to_string(oldest) + " (version " + oldest_version + ") and " + std::to_string(known) +
                        " (set it to sizeof(" + type + "))");
}

// A caller-owned buffer of `given` elements must hold `needed`: DN_EBUFSIZE naming it otherwise.
inline void check_buffer(size_t given, size_t needed, const char* name) {
  if (given < needed)
    fail(DN_EBUFSIZE, std::string(name) + " holds " + std::to_string(given) + ", " + std::to_string(needed) + " needed");
}

}  // namespace dn::capi

#include "denoise/status.h"

#include "bindings_c/guard.h"
#include "denoise/version.h"

namespace dn::capi {
namespace {
thread_local std::string last_error;
}

void set_last_error(const std::string& message) noexcept {
  try {
    last_error = message;
  } catch (...) {
    last_error.clear();  // out of memory while recording: an empty message is still never NULL
  }
}

}  // namespace dn::capi

extern "C" {

DN_API const char* dn_status_string(dn_status status) {
  switch (status) {
    case DN_OK: return "DN_OK: success";
    case DN_EINVAL: return "DN_EINVAL: invalid argument";
    case DN_ENOTFOUND: return "DN_ENOTFOUND: not found";
    case DN_EIO: return "DN_EIO: input/output error";
    case DN_EFORMAT: return "DN_EFORMAT: malformed or corrupt data";
    case DN_EVERSION: return "DN_EVERSION: unsupported version or struct size";
    case DN_EBUFSIZE: return "DN_EBUFSIZE: buffer too small";
    case DN_ESTATE: return "DN_ESTATE: call out of order";
    case DN_ENOMEM: return "DN_ENOMEM: out of memory";
    case DN_EUNSUPPORTED: return "DN_EUNSUPPORTED: not supported";
    case DN_EABORTED: return "DN_EABORTED: aborted by a callback";
    case DN_EINTERNAL: return "DN_EINTERNAL: internal error";
    default: return "unknown status";
  }
}

DN_API const char* dn_last_error(void) { return dn::capi::last_error.c_str(); }

DN_API const char* dn_version_string(void) { return DN_VERSION_STRING; }

DN_API uint32_t dn_version_number(void) { return DN_VERSION_NUMBER; }

}  // extern "C"

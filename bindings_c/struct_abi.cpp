#include "bindings_c/struct_abi.h"

namespace dn::capi::detail {

std::string known_sizes(const char* type, const uint32_t* sizes, size_t count) {
  std::string out = std::string(type) + ".struct_size must be ";
  for (size_t i = 0; i < count; ++i) out += (i ? (i + 1 == count ? " or " : ", ") : "") + std::to_string(sizes[i]);
  return out + (count > 1 ? " (the sizes of its releases)" : "") + " or larger with zeros past " +
         std::to_string(sizes[count - 1]);
}

bool is_zero(const void* bytes, size_t n) {
  const auto* b = static_cast<const unsigned char*>(bytes);
  for (size_t i = 0; i < n; ++i)
    if (b[i]) return false;
  return true;
}

}  // namespace dn::capi::detail

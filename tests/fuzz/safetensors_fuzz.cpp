// libFuzzer target: the safetensors reader (every checkpoint and replay episode goes through it). Any
// input must decode or throw dn::Error; anything else (another exception, a crash, a sanitizer report,
// a leak) is a bug. Build and run: tests/fuzz/run_fuzz.sh.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "core/error.h"
#include "nn/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    const auto content = dn::nn::decode_safetensors(std::string_view(reinterpret_cast<const char*>(data), size));
    // What decoded must be consistent: each tensor holds as many floats as its shape says.
    for (const auto& [name, tensor] : content.tensors)
      if (tensor.numel() != tensor.shape().numel()) __builtin_trap();
    for (const auto& [name, bytes] : content.byte_tensors)
      if (static_cast<int64_t>(bytes.data.size()) != bytes.shape.numel()) __builtin_trap();
  } catch (const dn::Error&) {
  }
  return 0;
}

// safetensors files (huggingface/safetensors "Format"): u64 little-endian header size N, N bytes of
// JSON header, then the byte buffer. We write and read named F32 tensors, U8 tensors (replay frames)
// and string `__metadata__`.
// Every malformed input (truncation, bad or overlapping offsets, holes, header over 100 MB, other dtypes,
// shape/size mismatch, invalid JSON or UTF-8) throws dn::Error with DN_EFORMAT and a message naming it.
#pragma once

#include <map>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "nn/tape.h"

namespace dn::nn {

inline constexpr uint64_t kSafetensorsMaxHeader = 100'000'000;

using TensorRefs = std::vector<std::pair<std::string, const Tensor*>>;
using Metadata = std::map<std::string, std::string>;

// A uint8 tensor (dtype U8), row-major.
struct ByteTensor {
  Shape shape;
  std::vector<uint8_t> data;
};
using ByteTensorRefs = std::vector<std::pair<std::string, const ByteTensor*>>;

struct SafetensorsContent {
  std::map<std::string, Tensor> tensors;
  std::map<std::string, ByteTensor> byte_tensors;
  Metadata metadata;
};

// Tensors sorted by name, header padded with spaces to a multiple of 8 bytes, as the reference writer does.
// Names are unique across `tensors` and `byte_tensors`.
std::string encode_safetensors(const TensorRefs& tensors, const Metadata& metadata = {},
                               const ByteTensorRefs& byte_tensors = {});
SafetensorsContent decode_safetensors(std::string_view bytes);

// File versions: DN_EIO when writing or reading fails, DN_ENOTFOUND when the file does not exist.
void save_safetensors(const std::string& path, const TensorRefs& tensors, const Metadata& metadata = {});
SafetensorsContent load_safetensors(const std::string& path);

// Parameters by their hierarchical names.
TensorRefs parameter_tensors(std::span<Parameter* const> params);
// Copies values into `params`; checks all names and shapes first, so on error nothing is changed.
void load_parameters(const SafetensorsContent& content, std::span<Parameter* const> params);

}  // namespace dn::nn

// Encoder runs: a directory holding one pretrained image encoder (`denoise pretrain` writes them) that
// `denoise regress --encoder DIR` fine-tunes like a trained run's encoder.
//   DIR/encoder.safetensors  the encoder's tensors ("encoder.*", the world-model conv encoder's names) and
//                            the pretraining head's ("projection.*"); metadata "denoise.encoder_run" = "1",
//                            "method", "env_id", "image_size", "cnn_depth", "embedding_size". Written last:
//                            its presence marks a finished run.
//   DIR/pretrain.json        how it was made: the options, the loss curve, the timings (for people).
#pragma once

#include <cstdint>
#include <string>

#include "nn/safetensors.h"

namespace dn::analysis {

// The world-model conv encoder's sizes (lib/model/conv_nets.h).
struct EncoderArchitecture {
  int image_size = 64;
  int64_t cnn_depth = 32, embedding_size = 1024;
};

struct EncoderRun {
  std::string dir, method, env_id;
  EncoderArchitecture architecture;
  nn::SafetensorsContent content;  // every tensor of the file, "encoder.*" among them
};

inline constexpr const char* kEncoderRunFile = "encoder.safetensors";

// Whether dir holds an encoder run (dir/encoder.safetensors exists).
bool is_encoder_run(const std::string& dir);
// Throws DN_ENOTFOUND (no encoder.safetensors in dir), DN_EFORMAT (not an encoder run: metadata missing or
// malformed, no "encoder." tensors).
EncoderRun load_encoder_run(const std::string& dir);

}  // namespace dn::analysis

#include "regress/encoder_run.h"

#include <filesystem>

#include "core/error.h"

namespace dn::analysis {

namespace {

int64_t metadata_int(const EncoderRun& run, const std::string& path, const std::string& key) {
  const auto it = run.content.metadata.find(key);
  if (it == run.content.metadata.end()) fail(DN_EFORMAT, path + ": the encoder run's metadata lacks '" + key + "'");
  try {
    size_t used = 0;
    const long long v = std::stoll(it->second, &used);
    if (used != it->second.size() || v < 1) throw std::invalid_argument(key);
    return v;
  } catch (const std::exception&) {
    fail(DN_EFORMAT, path + ": metadata '" + key + "' is '" + it->second + "', not a positive integer");
  }
}

}  // namespace

bool is_encoder_run(const std::string& dir) {
  std::error_code ec;
  return !dir.empty() && std::filesystem::is_regular_file(std::filesystem::path(dir) / kEncoderRunFile, ec);
}

EncoderRun load_encoder_run(const std::string& dir) {
  const std::string path = (std::filesystem::path(dir) / kEncoderRunFile).string();
  if (!is_encoder_run(dir)) fail(DN_ENOTFOUND, dir + " holds no encoder run (no " + kEncoderRunFile + ")");
  EncoderRun run;
  run.dir = dir;
  run.content = nn::load_safetensors(path);
  const auto& meta = run.content.metadata;
  const auto marker = meta.find("denoise.encoder_run");
  if (marker == meta.end() || marker->second != "1")
    fail(DN_EFORMAT, path + " is not an encoder run (its metadata lacks denoise.encoder_run = 1)");
  run.method = meta.count("method") ? meta.at("method") : "";
  run.env_id = meta.count("env_id") ? meta.at("env_id") : "";
  run.architecture.image_size = static_cast<int>(metadata_int(run, path, "image_size"));
  run.architecture.cnn_depth = metadata_int(run, path, "cnn_depth");
  run.architecture.embedding_size = metadata_int(run, path, "embedding_size");
  bool any = false;
  for (const auto& [name, tensor] : run.content.tensors) any = any || name.rfind("encoder.", 0) == 0;
  if (!any) fail(DN_EFORMAT, path + " holds no encoder.* tensors");
  return run;
}

}  // namespace dn::analysis

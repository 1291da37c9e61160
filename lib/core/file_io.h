// Writing whole files with errors that say which file and why: the one writer under checkpoints,
// replay episodes and safetensors files, so a full disk or a read-only directory reads the same everywhere.
#pragma once

#include <cerrno>
#include <cstring>
#include <fstream>
#include <string>
#include <string_view>

#include "core/error.h"

namespace dn {

// The whole of `content` into `path` (created or truncated), or DN_EIO naming the file and the reason
// (a full disk, a read-only directory): a short write never passes for a complete file.
inline void write_file(const std::string& path, std::string_view content) {
  errno = 0;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) fail(DN_EIO, "cannot create " + path + ": " + std::strerror(errno ? errno : EIO));
  out.write(content.data(), static_cast<std::streamsize>(content.size()));
  out.close();
  if (!out) fail(DN_EIO, "cannot write " + path + ": " + std::strerror(errno ? errno : EIO));
}

}  // namespace dn

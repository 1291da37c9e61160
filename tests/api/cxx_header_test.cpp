// The public headers compile as C++ with C linkage, and the version macros match the library.
#include <denoise/denoise.h>

#include <cstdio>
#include <cstring>

int main() {
  if (std::strcmp(dn_version_string(), DN_VERSION_STRING) != 0 || dn_version_number() != DN_VERSION_NUMBER) {
    std::printf("header/library version mismatch: %s vs %s\n", DN_VERSION_STRING, dn_version_string());
    return 1;
  }
  std::printf("1 passed, 0 failed\n");
  return 0;
}

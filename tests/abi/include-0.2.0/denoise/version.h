/* denoise/version.h: as 0.2.0 generated it (the old-caller test's headers) */
#ifndef DENOISE_VERSION_H
#define DENOISE_VERSION_H

#define DN_VERSION_MAJOR 0
#define DN_VERSION_MINOR 2
#define DN_VERSION_PATCH 0
#define DN_VERSION_STRING "0.2.0"
/* MAJOR*1000000 + MINOR*1000 + PATCH, for compile-time comparisons. */
#define DN_VERSION_NUMBER (DN_VERSION_MAJOR * 1000000 + DN_VERSION_MINOR * 1000 + DN_VERSION_PATCH)
#define DN_VERSION_CHECK(major, minor, patch) \
  (DN_VERSION_NUMBER >= ((major) * 1000000 + (minor) * 1000 + (patch)))

#endif /* DENOISE_VERSION_H */

/* A minimal C99 check macro for the C API tests: counts passes and failures, prints the last error. */
#ifndef DENOISE_TESTS_EXPECT_H
#define DENOISE_TESTS_EXPECT_H

#include <denoise/denoise.h>

#include <stdio.h>
#include <string.h>

static int passed = 0, failed = 0;

#define EXPECT(cond)                                                                                    \
  do {                                                                                                  \
    if (cond) {                                                                                         \
      ++passed;                                                                                         \
    } else {                                                                                            \
      ++failed;                                                                                         \
      fprintf(stderr, "%s:%d: FAILED: %s (last error: %s)\n", __FILE__, __LINE__, #cond, dn_last_error()); \
    }                                                                                                   \
  } while (0)

static inline int contains(const char* text, const char* part) { return text && strstr(text, part) != NULL; }

#endif /* DENOISE_TESTS_EXPECT_H */

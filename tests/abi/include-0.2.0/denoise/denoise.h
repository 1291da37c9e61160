/* denoise/denoise.h: the public C API of denoise (umbrella header).
 *
 * Conventions, for every call:
 * - Fallible calls return dn_status (DN_OK or a negative error); dn_last_error() then names the problem.
 * - Handles are opaque; X_create(&out, ...) writes a handle the caller owns, X_destroy(NULL) is a no-op.
 * - Structs that cross the ABI start with uint32_t struct_size, set by the caller to sizeof the struct.
 * - Buffers on hot paths are caller-owned; their sizes are passed and checked (DN_EBUFSIZE).
 * - No C++ exception, abort or exit ever leaves the library.
 * - An object is used by one thread at a time unless its call says otherwise.
 */
#ifndef DENOISE_DENOISE_H
#define DENOISE_DENOISE_H

#include "export.h"
#include <denoise/version.h> /* generated into the build tree */
#include "status.h"
#include "env.h"
#include "trainer.h"
#include "agent.h"
#include "bench.h"
#include "analysis.h"
#include "regress.h"

#endif /* DENOISE_DENOISE_H */

/* denoise/denoise.h: the public C API of denoise (umbrella header).
 *
 * Conventions, for every call:
 * - Fallible calls return dn_status (DN_OK or a negative error); dn_last_error() then names the problem.
 * - Handles are opaque; X_create(&out, ...) writes a handle the caller owns, X_destroy(NULL) is a no-op.
 * - Structs that cross the ABI start with uint32_t struct_size, set by the caller to sizeof the struct
 *   (the dn_*_init macros do). Struct sizes: fields are only ever appended, and every call accepts every
 *   size a struct has had in a release: an older caller's struct is read with the fields it lacks at their
 *   defaults, and written only as far as it reaches; a larger struct is accepted when its bytes past this
 *   library's struct are zero (read) and gets them zeroed (written). Any other size is DN_EVERSION. Structs
 *   the library hands to callbacks (dn_bench_row, dn_regress_progress) carry their own struct_size: read a
 *   field only when struct_size reaches past it. Arrays of structs (dn_plot_curve) step by the caller's
 *   struct_size. Before 0.7 the _init calls were functions without a size; binaries built then still call
 *   them, and they write the struct of the oldest release supported, 0.2 (tests/abi/struct_sizes.txt).
 * - Buffers on hot paths are caller-owned; their sizes are passed and checked (DN_EBUFSIZE).
 * - No C++ exception, abort or exit ever leaves the library.
 * - An object is used by one thread at a time unless its call says otherwise.
 * - Signals: while a call runs its matrix products (oneDNN's kernels), the calling thread holds the
 *   asynchronous signals (SIGINT, SIGTERM, SIGUSR1, SIGALRM, SIGPROF, ...; never SIGSEGV, SIGBUS, SIGFPE,
 *   SIGILL, SIGTRAP, SIGABRT, SIGSYS) and the library's OpenMP worker threads hold them for good, so a
 *   handler of yours runs between them, on a normal stack, at most one conv layer or one acting step
 *   late. (oneDNN 2.6's kernels point the stack pointer into the heap; a handler run inside one corrupted
 *   it.) A progress callback that returns nonzero is the way to stop a long call from a signal handler.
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

/* denoise/status.h: status codes, error messages and the library version.
 *
 * Every fallible call returns a dn_status: DN_OK (0) on success, a negative code on failure. After a
 * failure, dn_last_error() holds a human-readable message naming the problem. Nothing else is changed by
 * a failed call unless its documentation says so.
 */
#ifndef DENOISE_STATUS_H
#define DENOISE_STATUS_H

#include <stdint.h>

#include "export.h"

DN_BEGIN_DECL

/* Status of a call. Stored as int32_t (an enum's size is compiler-defined). */
typedef int32_t dn_status;

#define DN_OK 0
#define DN_EINVAL (-1)        /* an argument is invalid (NULL handle, NaN action, bad size) */
#define DN_ENOTFOUND (-2)     /* a named thing does not exist (env id, file, directory) */
#define DN_EIO (-3)           /* reading or writing a file or device failed */
#define DN_EFORMAT (-4)       /* a file or string is malformed or corrupt */
#define DN_EVERSION (-5)      /* a struct_size or file version this library does not know */
#define DN_EBUFSIZE (-6)      /* a caller buffer is too small; the message gives the size needed */
#define DN_ESTATE (-7)        /* a call out of order (step before reset) */
#define DN_ENOMEM (-8)        /* out of memory */
#define DN_EUNSUPPORTED (-9)  /* a feature not available in this build or on this machine */
#define DN_EABORTED (-10)     /* a callback asked to stop */
#define DN_EINTERNAL (-11)    /* a bug in denoise: please report the message */

/* Static, never-NULL name of a status ("DN_EINVAL: invalid argument"). Unknown codes give "unknown
 * status". Thread-safe. */
DN_API const char* dn_status_string(dn_status status);

/* Message of the last failed call on the calling thread, or "" if none failed yet. Never NULL. The
 * pointer stays valid until the next failing call on the same thread. Thread-local, so thread-safe. */
DN_API const char* dn_last_error(void);

/* Library version as "MAJOR.MINOR.PATCH" (static string) and as DN_VERSION_NUMBER. Compare with the
 * macros of denoise/version.h to detect a header/library mismatch. Thread-safe. */
DN_API const char* dn_version_string(void);
DN_API uint32_t dn_version_number(void);

DN_END_DECL

#endif /* DENOISE_STATUS_H */

/* denoise/export.h: symbol export and C linkage macros. */
#ifndef DENOISE_EXPORT_H
#define DENOISE_EXPORT_H

#if defined(DN_STATIC)
#  define DN_API
#elif defined(_WIN32)
#  if defined(DN_BUILDING_LIBRARY)
#    define DN_API __declspec(dllexport)
#  else
#    define DN_API __declspec(dllimport)
#  endif
#else
#  define DN_API __attribute__((visibility("default")))
#endif

#ifdef __cplusplus
#  define DN_BEGIN_DECL extern "C" {
#  define DN_END_DECL }
#else
#  define DN_BEGIN_DECL
#  define DN_END_DECL
#endif

#endif /* DENOISE_EXPORT_H */

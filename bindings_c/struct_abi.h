// The struct_size promise of the C ABI: every public struct accepts every size it has had in a release, so
// a caller built against older headers keeps working (the fields it does not know take their defaults, or
// are not written), and a larger size whose extra bytes are zero (a newer caller that sets no new field).
// Each struct's release sizes are listed here once, oldest first; the last must be this library's sizeof,
// so appending a field without recording the old size fails to compile.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <iterator>
#include <string>

#include "bindings_c/guard.h"
#include "core/error.h"
#include "denoise/denoise.h"

namespace dn::capi {

template <typename T>
struct StructSizes;  // static constexpr const char* name; static constexpr uint32_t sizes[] (oldest first)

#define DN_STRUCT_SIZES(T, ...)                                                                         \
  template <>                                                                                          \
  struct StructSizes<T> {                                                                              \
    static constexpr const char* name = #T;                                                            \
    static constexpr uint32_t sizes[] = {__VA_ARGS__};                                                 \
    static_assert(sizes[std::size(sizes) - 1] == sizeof(T), #T " grew: append its old size here"); \
  }

// Sizes at the releases that had the struct (x86-64 and every LP64 target); a struct absent from a release
// had none. Release history: tests/abi/struct_sizes.txt (tests/abi/struct_sizes.sh measures it from git).
DN_STRUCT_SIZES(dn_env_params, 24, 32, 40);       // 0.1; 0.2 appended action_repeat; 0.8 image_size
DN_STRUCT_SIZES(dn_env_info, 56);                 // 0.1
DN_STRUCT_SIZES(dn_step_result, 20);              // 0.1
DN_STRUCT_SIZES(dn_trainer_params, 80, 88);       // 0.1; 0.8 appended distributed
DN_STRUCT_SIZES(dn_agent_info, 48, 56);           // 0.1; 0.4 appended state_dim, then 4 bytes of padding
DN_STRUCT_SIZES(dn_eval_params, 56);              // 0.4
DN_STRUCT_SIZES(dn_encode_params, 24);            // 0.1
DN_STRUCT_SIZES(dn_probe_params, 32);             // 0.1
DN_STRUCT_SIZES(dn_probe_result, 56);             // 0.1
DN_STRUCT_SIZES(dn_plot_params, 24);              // 0.1
DN_STRUCT_SIZES(dn_plot_curve, 40);               // 0.1
DN_STRUCT_SIZES(dn_bench_row, 72, 104);           // 0.1; 0.3 appended flops, peak_gflops, peak_fraction, cpu_model
DN_STRUCT_SIZES(dn_bench_nn_params, 40);          // 0.1
DN_STRUCT_SIZES(dn_bench_train_params, 80, 88);   // 0.1; 0.4 appended state_dim
DN_STRUCT_SIZES(dn_regress_params, 128, 136);     // 0.1; 0.9 appended frames
DN_STRUCT_SIZES(dn_regress_result, 120);          // 0.1
DN_STRUCT_SIZES(dn_regress_progress, 64);         // 0.1
DN_STRUCT_SIZES(dn_pretrain_params, 112);         // 0.9
DN_STRUCT_SIZES(dn_pretrain_result, 104);         // 0.9
DN_STRUCT_SIZES(dn_pretrain_progress, 72);        // 0.9

// An older size must end where the first appended field starts (no padding of the old struct may overlap it).
static_assert(offsetof(dn_env_params, action_repeat) == 24);
static_assert(offsetof(dn_env_params, image_size) == 32);  // past the 0.2 size: its padding is never read
static_assert(offsetof(dn_agent_info, state_dim) == 48);
static_assert(offsetof(dn_bench_row, flops) == 72);
static_assert(offsetof(dn_bench_train_params, state_dim) == 80);
static_assert(offsetof(dn_trainer_params, distributed) == 80);
static_assert(offsetof(dn_regress_params, frames) == 128);

namespace detail {
std::string known_sizes(const char* type, const uint32_t* sizes, size_t count);
bool is_zero(const void* bytes, size_t n);
}  // namespace detail

// How many of the caller's bytes this library reads or writes for a struct_size: an older release's size
// itself, this library's size for it or anything larger. Throws DN_EVERSION for any other size.
template <typename T>
size_t struct_bytes(uint32_t given) {
  using S = StructSizes<T>;
  if (given >= sizeof(T)) return sizeof(T);
  for (uint32_t s : S::sizes)
    if (given == s) return s;
  fail(DN_EVERSION, detail::known_sizes(S::name, S::sizes, std::size(S::sizes)) + ", not " + std::to_string(given) +
                        " (set struct_size to sizeof(" + S::name + "), or call its _init)");
}

// An input struct: `defaults` with the caller's bytes over it (given->struct_size of them). A larger struct
// than this library's must hold zeros past it: a field this library does not know cannot be honoured.
template <typename T>
T read_struct(const T* given, const T& defaults) {
  T out = defaults;
  const size_t n = struct_bytes<T>(given->struct_size);
  if (given->struct_size > sizeof(T) &&
      !detail::is_zero(reinterpret_cast<const unsigned char*>(given) + sizeof(T), given->struct_size - sizeof(T)))
    fail(DN_EVERSION, std::string(StructSizes<T>::name) + ".struct_size is " + std::to_string(given->struct_size) +
                          " and sets fields after byte " + std::to_string(sizeof(T)) +
                          ", which this library (" DN_VERSION_STRING ") does not know");
  std::memcpy(&out, given, n);
  out.struct_size = static_cast<uint32_t>(sizeof(T));
  return out;
}

// `value` into a caller's struct of `size` bytes: as many bytes as it holds, zeros past this library's
// struct, struct_size = size. Nothing is written for a size no release had (DN_EVERSION).
template <typename T>
void write_struct(T* out, uint32_t size, const T& value) {
  const size_t n = struct_bytes<T>(size);
  std::memcpy(out, &value, n);
  if (size > sizeof(T)) std::memset(reinterpret_cast<unsigned char*>(out) + sizeof(T), 0, size - sizeof(T));
  out->struct_size = size;
}

// An output struct, sized by the caller's out->struct_size.
template <typename T>
void write_struct(T* out, const T& value) {
  write_struct(out, out->struct_size, value);
}

// The body of every dn_*_init_size function.
template <typename T>
dn_status init_size(const char* function, T* params, uint32_t size, const T& defaults) {
  return guard(function, [&] {
    require(params, "params");
    write_struct(params, size, defaults);
  });
}

}  // namespace dn::capi

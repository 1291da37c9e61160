// The _init functions as binaries built against pre-0.7 headers call them: without the caller's size.
// Since 0.7 the headers' dn_*_init are macros over dn_*_init_size with the caller's sizeof; these symbols
// stay for the older binaries and write the struct of the oldest release supported, 0.2 (or the struct's
// first release, if later): never more bytes than such a caller has. A 0.4-0.6 binary that sets
// dn_bench_train_params.state_dim after dn_bench_train_params_init therefore gets the default 17.
#include "bindings_c/struct_abi.h"

#undef dn_env_params_init
#undef dn_trainer_params_init
#undef dn_eval_params_init
#undef dn_encode_params_init
#undef dn_probe_params_init
#undef dn_plot_params_init
#undef dn_bench_nn_params_init
#undef dn_bench_train_params_init
#undef dn_regress_params_init

namespace {

// The size of T at 0.2, or at its first release when that is later.
template <typename T>
constexpr uint32_t legacy_size() {
  return dn::capi::StructSizes<T>::sizes[0];
}
template <>
constexpr uint32_t legacy_size<dn_env_params>() {
  return 32;  // 0.2 appended action_repeat; 0.1's binaries (24 bytes) are not supported
}
static_assert(legacy_size<dn_bench_train_params>() == 80, "the 0.2 size of dn_bench_train_params");

}  // namespace

extern "C" {

#define DN_LEGACY_INIT(T)                                       \
  DN_API void T##_init(T* params);                              \
  DN_API void T##_init(T* params) {                             \
    if (params) T##_init_size(params, legacy_size<T>()); \
  }

DN_LEGACY_INIT(dn_env_params)
DN_LEGACY_INIT(dn_trainer_params)
DN_LEGACY_INIT(dn_eval_params)
DN_LEGACY_INIT(dn_encode_params)
DN_LEGACY_INIT(dn_probe_params)
DN_LEGACY_INIT(dn_plot_params)
DN_LEGACY_INIT(dn_bench_nn_params)
DN_LEGACY_INIT(dn_bench_train_params)
DN_LEGACY_INIT(dn_regress_params)

#undef DN_LEGACY_INIT

}  // extern "C"

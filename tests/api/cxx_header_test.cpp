// The public headers compile as C++ with C linkage, the ABI structs keep their frozen layout, and the
// version macros match the library.
#include <denoise/denoise.h>

#include <cstddef>
#include <cstdio>
#include <cstring>

// Layout of version 0 of the ABI structs (x86-64 / LP64). Appending a field changes the size, which is
// how the library tells old callers from new ones; moving a field must fail here.
static_assert(offsetof(dn_env_info, struct_size) == 0);
static_assert(offsetof(dn_env_info, action_dim) == 4);
static_assert(offsetof(dn_env_info, noise_state_dim) == 24);
static_assert(offsetof(dn_env_info, action_repeat) == 32);
static_assert(offsetof(dn_env_info, control_timestep) == 40);
static_assert(sizeof(dn_env_info) == 56);
static_assert(offsetof(dn_step_result, reward) == 4);
static_assert(offsetof(dn_step_result, episode_step) == 16);
static_assert(sizeof(dn_step_result) == 20);
static_assert(offsetof(dn_env_params, video_dir) == 8);
static_assert(offsetof(dn_env_params, action_repeat) == 24);  // 0.2.0 appended it; 0.1's size was 24
static_assert(offsetof(dn_env_params, image_size) == 32);  // 0.8.0 appended it past the 0.2 size
static_assert(sizeof(dn_env_params) == 40);
static_assert(offsetof(dn_agent_info, env_steps) == 32);
static_assert(offsetof(dn_agent_info, test_mode) == 40);
static_assert(offsetof(dn_agent_info, action_repeat) == 44);  // 0.2.0: in 0.1's tail padding
static_assert(offsetof(dn_agent_info, state_dim) == 48);  // 0.4.0 appended it; 0.2's size was 48
static_assert(sizeof(dn_agent_info) == 56);
static_assert(offsetof(dn_eval_params, seed) == 8);  // 0.4.0
static_assert(offsetof(dn_eval_params, env_id) == 32);
static_assert(offsetof(dn_eval_params, user) == 48);
static_assert(sizeof(dn_eval_params) == 56);
static_assert(sizeof(dn_status) == 4);

int main() {
  if (std::strcmp(dn_version_string(), DN_VERSION_STRING) != 0 || dn_version_number() != DN_VERSION_NUMBER) {
    std::printf("header/library version mismatch: %s vs %s\n", DN_VERSION_STRING, dn_version_string());
    return 1;
  }
  dn_env_info info = DN_ENV_INFO_INIT;
  dn_step_result result = DN_STEP_RESULT_INIT;
  if (info.struct_size != sizeof info || result.struct_size != sizeof result) return 1;
  std::printf("1 passed, 0 failed\n");
  return 0;
}

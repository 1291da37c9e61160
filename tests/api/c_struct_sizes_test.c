/* The struct_size promise (denoise.h, "Struct sizes"), for every _init_size call and the pre-0.7 _init
 * symbols: every release size is written exactly that far, a larger struct gets zeros past the library's,
 * any other size is DN_EVERSION with nothing written; and on the read side a larger struct is accepted
 * only when its extra bytes are zero, an output struct is written only as far as the caller's reaches. */
#include <denoise/denoise.h>

#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include "expect.h"

/* The exported symbols that binaries built against pre-0.7 headers call (the headers now map the names to
 * dn_*_init_size with the caller's sizeof). */
#undef dn_env_params_init
#undef dn_trainer_params_init
#undef dn_eval_params_init
#undef dn_encode_params_init
#undef dn_probe_params_init
#undef dn_plot_params_init
#undef dn_bench_nn_params_init
#undef dn_bench_train_params_init
#undef dn_regress_params_init

#define STRUCTS(X)                                            \
  X(dn_env_params, 32, 24, 32, 40)                            \
  X(dn_trainer_params, 80, 80, 88, 0)                         \
  X(dn_eval_params, 56, 56, 0, 0)                             \
  X(dn_encode_params, 24, 24, 0, 0)                           \
  X(dn_probe_params, 32, 32, 0, 0)                            \
  X(dn_plot_params, 24, 24, 0, 0)                             \
  X(dn_bench_nn_params, 40, 40, 0, 0)                         \
  X(dn_bench_train_params, 80, 80, 88, 0)                     \
  X(dn_regress_params, 128, 128, 136, 0)

/* X(type, size the pre-0.7 symbol writes, release sizes (0-terminated, up to 3)) */
#define DECLARE(T, legacy, s0, s1, s2)                                                       \
  DN_API void T##_init(T* params);                                                           \
  static dn_status sized_##T(void* p, uint32_t n) { return T##_init_size((T*)p, n); }       \
  static void legacy_##T(void* p) { T##_init((T*)p); }
STRUCTS(DECLARE)

typedef struct {
  const char* name;
  size_t size;
  uint32_t legacy;
  uint32_t releases[3];
  dn_status (*sized)(void*, uint32_t);
  void (*legacy_init)(void*);
} entry;

#define ENTRY(T, legacy, s0, s1, s2) {#T, sizeof(T), legacy, {s0, s1, s2}, sized_##T, legacy_##T},
static const entry entries[] = {STRUCTS(ENTRY)};

enum { BUF = 512, FILL = 0xAB };
static unsigned char buf[BUF], ref[BUF];

static int untouched_from(size_t from) {
  size_t i;
  for (i = from; i < BUF; ++i)
    if (buf[i] != FILL) return 0;
  return 1;
}

static uint32_t size_field(void) {
  uint32_t s;
  memcpy(&s, buf, sizeof s);
  return s;
}

int main(void) {
  size_t k, r, i;
  for (k = 0; k < sizeof entries / sizeof entries[0]; ++k) {
    const entry* e = &entries[k];
    /* This library's size: the defaults, the reference for the older sizes. */
    memset(ref, FILL, BUF);
    EXPECT(e->sized(ref, (uint32_t)e->size) == DN_OK);
    for (r = 0; r < 3 && e->releases[r]; ++r) {
      const uint32_t s = e->releases[r];
      memset(buf, FILL, BUF);
      EXPECT(e->sized(buf, s) == DN_OK);
      EXPECT(size_field() == s);
      EXPECT(memcmp(buf + 4, ref + 4, s - 4) == 0); /* the old fields take the same defaults */
      if (!untouched_from(s)) printf("%s: init_size(%u) wrote past %u bytes\n", e->name, s, s);
      EXPECT(untouched_from(s));
    }
    EXPECT(e->releases[r - 1] == e->size); /* the table above knows this library's size */
    /* A newer caller's larger struct: zeros past this library's. */
    memset(buf, FILL, BUF);
    EXPECT(e->sized(buf, (uint32_t)e->size + 16) == DN_OK);
    EXPECT(size_field() == e->size + 16 && memcmp(buf + 4, ref + 4, e->size - 4) == 0);
    for (i = e->size; i < e->size + 16; ++i) EXPECT(buf[i] == 0);
    EXPECT(untouched_from(e->size + 16));
    /* Sizes no release had: refused, nothing written. */
    {
      const uint32_t bad[3] = {0, 4, (uint32_t)e->size - 4};
      for (i = 0; i < 3; ++i) {
        int known = 0;
        for (r = 0; r < 3 && e->releases[r]; ++r) known |= e->releases[r] == bad[i];
        if (known) continue;
        memset(buf, FILL, BUF);
        EXPECT(e->sized(buf, bad[i]) == DN_EVERSION);
        EXPECT(contains(dn_last_error(), e->name) && contains(dn_last_error(), "struct_size"));
        EXPECT(untouched_from(0));
      }
    }
    EXPECT(e->sized(NULL, (uint32_t)e->size) == DN_EINVAL);
    /* The pre-0.7 symbol: the 0.2 struct (or the struct's first release), never more. */
    memset(buf, FILL, BUF);
    e->legacy_init(buf);
    EXPECT(size_field() == e->legacy && memcmp(buf + 4, ref + 4, e->legacy - 4) == 0);
    EXPECT(untouched_from(e->legacy));
    e->legacy_init(NULL); /* a no-op, as it always was */
  }

  /* Reading: a larger dn_env_params is accepted with zeros past the library's struct, refused otherwise. */
  {
    union {
      dn_env_params p;
      unsigned char bytes[sizeof(dn_env_params) + 16];
    } big;
    dn_env* env = NULL;
    dn_env_info info = DN_ENV_INFO_INIT;
    memset(&big, 0, sizeof big);
    dn_env_params_init_size(&big.p, (uint32_t)sizeof big);
    big.p.action_repeat = 4;
    EXPECT(dn_env_create_with_params(&env, "reacher_easy", 1, &big.p) == DN_OK);
    EXPECT(env && dn_env_get_info(env, &info) == DN_OK && info.action_repeat == 4);
    dn_env_destroy(env);
    env = NULL;
    big.bytes[sizeof(dn_env_params) + 3] = 1;
    EXPECT(dn_env_create_with_params(&env, "reacher_easy", 1, &big.p) == DN_EVERSION);
    EXPECT(contains(dn_last_error(), "does not know") && env == NULL);
  }
  /* Writing: a larger dn_env_info is filled as far as the library's struct goes, zeroed after it; an
   * older size (none yet for dn_env_info) or a bad one gets nothing. */
  {
    union {
      dn_env_info info;
      unsigned char bytes[sizeof(dn_env_info) + 16];
    } big;
    dn_env* env = NULL;
    EXPECT(dn_env_create(&env, "reacher_easy", 1) == DN_OK);
    memset(&big, FILL, sizeof big);
    big.info.struct_size = (uint32_t)sizeof big;
    EXPECT(dn_env_get_info(env, &big.info) == DN_OK);
    EXPECT(big.info.struct_size == sizeof big && big.info.action_dim == 2 && big.info.obs_height == 64);
    for (i = sizeof(dn_env_info); i < sizeof big; ++i) EXPECT(big.bytes[i] == 0);
    memset(&big, FILL, sizeof big);
    big.info.struct_size = (uint32_t)sizeof(dn_env_info) - 8;
    EXPECT(dn_env_get_info(env, &big.info) == DN_EVERSION);
    EXPECT(big.bytes[8] == FILL);
    dn_env_destroy(env);
  }
  printf("c_struct_sizes_test: %d passed, %d failed\n", passed, failed);
  return failed ? 1 : 0;
}

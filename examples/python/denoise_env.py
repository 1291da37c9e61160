#!/usr/bin/env python3
"""Gymnasium-style Python bindings over libdenoise.so with ctypes (standard library only; numpy optional).

    env = DenoiseEnv("reacher_easy", seed=0)
    obs, info = env.reset()
    obs, reward, terminated, truncated, info = env.step([0.5, -0.5])

Observations are written by the library straight into a buffer owned by the wrapper; with numpy they are
returned as a (H, W, 3) uint8 array viewing that buffer (no copy: the next step overwrites it, so copy it
to keep it), without numpy as a memoryview. Run as a script to play one random episode:
    python3 denoise_env.py [--lib PATH/libdenoise.so] [--env ID] [--seed S]
"""
import argparse
import ctypes
import os
import random

try:
    import numpy as np
except ImportError:  # numpy is optional
    np = None


class EnvInfo(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("action_dim", ctypes.c_int32), ("obs_height", ctypes.c_int32),
                ("obs_width", ctypes.c_int32), ("obs_channels", ctypes.c_int32), ("state_dim", ctypes.c_int32),
                ("noise_state_dim", ctypes.c_int32), ("max_episode_steps", ctypes.c_int32),
                ("action_repeat", ctypes.c_int32), ("control_timestep", ctypes.c_double),
                ("physics_timestep", ctypes.c_double)]


class StepResult(ctypes.Structure):
    _fields_ = [("struct_size", ctypes.c_uint32), ("reward", ctypes.c_float), ("terminated", ctypes.c_int32),
                ("truncated", ctypes.c_int32), ("episode_step", ctypes.c_int32)]


class DenoiseError(RuntimeError):
    """A failed call: the status code and the library's message."""

    def __init__(self, status, message):
        super().__init__(f"{message} (status {status})")
        self.status = status


def load_library(path=None):
    """Load libdenoise.so from `path`, $DENOISE_LIB, or the default build tree next to this file."""
    here = os.path.dirname(os.path.abspath(__file__))
    path = path or os.environ.get("DENOISE_LIB") or os.path.join(here, "..", "..", "build", "lib", "libdenoise.so")
    lib = ctypes.CDLL(path)
    c_env = ctypes.c_void_p
    signatures = {
        "dn_last_error": (ctypes.c_char_p, []),
        "dn_version_string": (ctypes.c_char_p, []),
        "dn_env_count": (ctypes.c_size_t, []),
        "dn_env_id": (ctypes.c_char_p, [ctypes.c_size_t]),
        "dn_env_create": (ctypes.c_int32, [ctypes.POINTER(c_env), ctypes.c_char_p, ctypes.c_uint64]),
        "dn_env_destroy": (None, [c_env]),
        "dn_env_get_info": (ctypes.c_int32, [c_env, ctypes.POINTER(EnvInfo)]),
        "dn_env_reset": (ctypes.c_int32, [c_env, ctypes.c_void_p, ctypes.c_size_t]),
        "dn_env_step": (ctypes.c_int32, [c_env, ctypes.POINTER(ctypes.c_float), ctypes.c_size_t, ctypes.c_void_p,
                                         ctypes.c_size_t, ctypes.POINTER(StepResult)]),
        "dn_env_get_state": (ctypes.c_int32, [c_env, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t]),
        "dn_env_get_noise_state": (ctypes.c_int32, [c_env, ctypes.POINTER(ctypes.c_double), ctypes.c_size_t]),
    }
    for name, (restype, argtypes) in signatures.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
    return lib


class DenoiseEnv:
    """One environment; reset/step follow Gymnasium (terminated, truncated)."""

    def __init__(self, env_id="reacher_easy", seed=0, lib=None):
        self._lib = lib or load_library()
        self._env = ctypes.c_void_p()
        self._check(self._lib.dn_env_create(ctypes.byref(self._env), env_id.encode(), seed))
        self.info = EnvInfo(struct_size=ctypes.sizeof(EnvInfo))
        self._check(self._lib.dn_env_get_info(self._env, ctypes.byref(self.info)))
        shape = (self.info.obs_height, self.info.obs_width, self.info.obs_channels)
        self._obs = (ctypes.c_uint8 * (shape[0] * shape[1] * shape[2]))()
        self._obs_view = np.frombuffer(self._obs, dtype=np.uint8).reshape(shape) if np else memoryview(self._obs)
        self._action = (ctypes.c_float * self.info.action_dim)()
        self._result = StepResult(struct_size=ctypes.sizeof(StepResult))

    def _check(self, status):
        if status != 0:
            raise DenoiseError(status, self._lib.dn_last_error().decode())

    def reset(self):
        self._check(self._lib.dn_env_reset(self._env, ctypes.addressof(self._obs), len(self._obs)))
        return self._obs_view, {}

    def step(self, action):
        if len(action) != self.info.action_dim:
            raise ValueError(f"action has {len(action)} values, the env expects {self.info.action_dim}")
        for i, a in enumerate(action):
            self._action[i] = float(a)
        self._check(self._lib.dn_env_step(self._env, self._action, self.info.action_dim, ctypes.addressof(self._obs),
                                          len(self._obs), ctypes.byref(self._result)))
        r = self._result
        return self._obs_view, float(r.reward), bool(r.terminated), bool(r.truncated), {"episode_step": r.episode_step}

    def state(self):
        out = (ctypes.c_double * self.info.state_dim)()
        self._check(self._lib.dn_env_get_state(self._env, out, self.info.state_dim))
        return list(out)

    def close(self):
        if self._env:
            self._lib.dn_env_destroy(self._env)
            self._env = ctypes.c_void_p()

    def __del__(self):
        self.close()


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lib", help="path of libdenoise.so")
    parser.add_argument("--env", default="reacher_easy")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    lib = load_library(args.lib)
    env = DenoiseEnv(args.env, args.seed, lib)
    rng = random.Random(args.seed)
    obs, _ = env.reset()
    first = bytes(obs) if np is None else obs.copy()
    total, steps, done = 0.0, 0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step([rng.uniform(-1, 1) for _ in range(env.info.action_dim)])
        total += reward
        steps += 1
        done = terminated or truncated
    changed = (bytes(obs) != first) if np is None else bool((obs != first).any())
    try:  # errors surface as exceptions with the library's message
        env.step([0.0] * env.info.action_dim)
        raise SystemExit("stepping a finished episode must fail")
    except DenoiseError as e:
        assert "reset" in str(e), e
    env.close()
    assert steps == env.info.max_episode_steps and changed
    print(f"{args.env}: return {total:.1f} over {steps} steps, numpy={'yes' if np else 'no'}, "
          f"denoise {lib.dn_version_string().decode()}")
    print("1 passed, 0 failed")


if __name__ == "__main__":
    main()

"""Shared fixtures. Tests that need ../shared data skip without it, except under CI (CI=true)."""

from __future__ import annotations

import importlib
import importlib.util
import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_PUSHT = REPO.parent / "shared" / "data" / "pusht" / "pusht_cchi_v7_replay.zarr"


def _need(path: pathlib.Path, what: str) -> pathlib.Path:
  if path.exists():
    return path
  msg = f"{what} not found at {path} (set EJAX_PUSHT_ZARR)"
  if os.environ.get("CI", "").lower() == "true":
    pytest.fail(msg + " -- under CI the shared data must be present")
  pytest.skip(msg)


MAX_WORKERS = 4  # each worker is a JAX process (~1-2 GB) and compiles on one thread


def pytest_xdist_auto_num_workers(config) -> int:
  """``-n auto`` (pyproject's addopts): one worker per core, at most MAX_WORKERS."""
  return max(1, min(os.cpu_count() or 1, MAX_WORKERS))


_FRESH_CACHE: list[str] = []  # the cache directory this process made (the controller's), removed at the end

# Tests check behaviour, not speed, and compiling is most of a CPU test's time: XLA skips its slow
# optimisations for the whole run (every xdist worker and test subprocess inherits XLA_FLAGS), which took
# the suite from 1,655 to 965 s on this repo's 2-core machine. The few tests whose graphs run long enough
# to want optimised code ask for it per jit (``OPTIMISED``, envs.base's). An XLA_FLAGS already set is left
# alone; EJAX_TEST_FAST_COMPILE=off keeps XLA's defaults.
FAST_COMPILE = "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"


def __getattr__(name: str):
  """``from conftest import OPTIMISED``: envs.base's, imported on first use (importing jax here, before
  pytest_configure has set JAX_COMPILATION_CACHE_DIR, would leave the tests without their cache)."""
  if name == "OPTIMISED":
    from envs.base import OPTIMISED
    return OPTIMISED
  raise AttributeError(name)


def perturbed(params, scale=0.1):
  """Every leaf nudged off its initialisation (LayerNorms (1, 0), biases and adaLN-Zero's modulations 0), so
  that each one's role shows in a comparison of two implementations."""
  import jax
  leaves, tree = jax.tree.flatten(params)
  keys = jax.random.split(jax.random.key(7), len(leaves))
  return jax.tree.unflatten(tree, [x + scale * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])


def benchmark_script(name: str):
  """benchmarks/<name>.py imported as a module (the scripts are not a package)."""
  spec = importlib.util.spec_from_file_location(f"bench_{name}", REPO / "benchmarks" / f"{name}.py")
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def pytest_configure(config):
  if "XLA_FLAGS" not in os.environ and os.environ.get("EJAX_TEST_FAST_COMPILE", "") != "off":
    os.environ["XLA_FLAGS"] = FAST_COMPILE
  _use_one_compilation_cache()


def _use_one_compilation_cache():
  """One persistent XLA compilation cache for the whole run: the controller makes a fresh directory and
  every xdist worker and test subprocess inherits it, so a graph that several tests build alike (a smoke
  config's train step, the PushT rollout) compiles once per run. Fresh per run, so a run costs what CI's
  clean checkout does; EJAX_TEST_XLA_CACHE=DIR keeps one across runs, =off disables it."""
  if "JAX_COMPILATION_CACHE_DIR" in os.environ:
    return
  choice = os.environ.get("EJAX_TEST_XLA_CACHE", "")
  if choice == "off":
    return
  if not choice:
    import tempfile
    choice = tempfile.mkdtemp(prefix="ejax-xla-cache-")
    _FRESH_CACHE.append(choice)
  os.environ["JAX_COMPILATION_CACHE_DIR"] = choice


def pytest_unconfigure(config):
  import shutil
  for path in _FRESH_CACHE:  # the controller's unconfigure runs after its workers have ended
    shutil.rmtree(path, ignore_errors=True)


@pytest.fixture(scope="session")
def pusht_zarr() -> pathlib.Path:
  return _need(pathlib.Path(os.environ.get("EJAX_PUSHT_ZARR", DEFAULT_PUSHT)), "PushT zarr")


@pytest.fixture
def write_replay_zarr(tmp_path):
  """Factory: write a small Diffusion Policy-style zarr v2 replay buffer (blosc, like the real one).

  write(data: dict key -> (N, ...) array, episode_ends, name="replay.zarr", chunk=4,
        empty_chunks=True) -> path; empty_chunks=False is zarr 3's default (all-fill chunks not stored).
  """
  import numcodecs
  import numpy as np
  import zarr

  def write(data, episode_ends, name="replay.zarr", chunk=4, empty_chunks=True):
    path = tmp_path / name
    root = zarr.open_group(str(path), mode="w", zarr_format=2)
    group = root.create_group("data")
    blosc = numcodecs.Blosc(cname="zstd", clevel=5, shuffle=2)
    for key, value in data.items():
      value = np.asarray(value)
      # write_empty_chunks: store all-fill chunks too, as the zarr 2 library that wrote DP's data did.
      arr = group.create_array(key, shape=value.shape, dtype=value.dtype, chunks=(chunk,) + value.shape[1:],
                               compressor=blosc, config={"write_empty_chunks": empty_chunks})
      arr[:] = value
    ends = np.asarray(episode_ends, np.int64)
    meta = root.create_group("meta")
    meta.create_array("episode_ends", shape=ends.shape, dtype=ends.dtype, chunks=ends.shape or (1,))[:] = ends
    return path

  return write


@pytest.fixture
def write_robomimic_demos():
  """Factory: a small Robomimic HDF5 with an arm task's low-dim keys and random values, every demo under
  ``mask/train`` (the arm tasks' smoke tests check plumbing, not learning).

  write(path, object_dim, seed, num=3, steps=12) -> path
  """
  import numpy as np

  from ejax.data import episodes, robomimic_hdf5

  def write(path, object_dim: int, seed: int, num: int = 3, steps: int = 12) -> pathlib.Path:
    rng = np.random.default_rng(seed)
    dims = {"object": object_dim, "robot0_eef_pos": 3, "robot0_eef_quat": 4, "robot0_gripper_qpos": 2}
    eps = [{"actions": rng.uniform(-1, 1, (steps, 7)),
            **{f"obs/{k}": rng.normal(size=(steps, n)).astype(np.float32) for k, n in dims.items()}}
           for _ in range(num)]
    return robomimic_hdf5.write(path, episodes.from_episodes(eps, "test"),
                                masks={"train": [f"demo_{i}" for i in range(num)]})

  return write


def _need_module(name: str):
  """Import a test-only dependency; skip without it, except under CI where it must be installed."""
  try:
    return importlib.import_module(name)
  except ImportError as err:
    msg = f"{name} not importable ({err}); install gym-pusht as in scripts/setup.sh"
    if os.environ.get("CI", "").lower() == "true":
      pytest.fail(msg + " -- under CI the reference must be present")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def pusht_reference():
  """envs.pusht.reference (gym-pusht / pymunk helpers); skips without gym-pusht unless CI=true."""
  _need_module("gym_pusht")
  return importlib.import_module("envs.pusht.reference")


@pytest.fixture(scope="session")
def pusht_env():
  """One PushT env for the whole session (its jitted functions compile once per shape)."""
  from envs.pusht import env as pusht_env_module

  return pusht_env_module.PushT(max_steps=300)


@pytest.fixture(scope="session")
def pusht_jit(pusht_env):
  """(jit(reset_to), jit(step)) of the session env, single (unbatched) env: compiled once per session."""
  reset_to = env_jit(pusht_env, pusht_env.reset_to, static_argnames=("legacy", "settle"))
  return reset_to, env_jit(pusht_env, pusht_env.step)


def env_jit(env, fn, **kwargs):
  """``jax.jit(fn)`` for a graph that resets or steps the MJX ``env``, with the XLA options the library jits
  its env graphs with (``env.compiler_options``; on CPU XLA's legacy emitters, which compile PushT's graphs
  in under half the time: ``vmap(reset_to)`` 4.5 s instead of 12 s, ``step`` 4.8 s instead of 10.5 s, to
  the same bits)."""
  import jax
  return jax.jit(fn, compiler_options=env.compiler_options, **kwargs)

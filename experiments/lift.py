"""robomimic Lift (MJX port, envs/robomimic) from low-dim observations, Energy Policy.

Data: 200 scripted-expert demonstrations made in batched MJX and stored as Robomimic HDF5 (the same
keys as robomimic's lift/ph/low_dim.hdf5, so the config reads a real robomimic file unchanged):

    python -m ejax.data.generate --task lift --num 200 --out ~/.cache/ejax/data/lift_mjx_200.hdf5

    python -m ejax.train --exp lift                 # the 1.97 M-parameter policy RESULTS.md measured
    python -m ejax.train --exp lift:large           # PushT's 8 x 256 backbone (not measured on an arm task)
    python -m ejax.train --exp lift:abs             # the default on absolute actions (0.999 on 1,000 CPU eps)
    python -m ejax.train --exp lift:delta           # the same as the default (Can's and Square's are abs)
    python -m ejax.train --exp lift:smoke           # seconds of training on a CPU; what the tests run

Observations: robomimic's low-dim set (object 10, robot0_eef_pos 3, robot0_eef_quat 4,
robot0_gripper_qpos 2); actions: the 7-D OSC_POSE deltas. Evaluation: the batched evaluator on the
MJX Lift, 400 steps (robomimic's rollout horizon), success = cube lifted. The energy head runs without its
noise at inference (`model.noise_scale=0`; `ejax.evaluate --noise-scale` sweeps it).

Result (benchmarks/RESULTS.md): the default, trained and evaluated on a 2-core CPU (~30 min of training),
lifts the cube in 1,000 of 1,000 episodes; trained on an H200 (46 s), 1,000 of 1,000 too, and four seeds
trained there in one graph 0.999, 0.997, 0.998, 0.999 on the same 1,000 episodes, and on demonstrations that
run 10 steps past their first success (the generator's default since 2026-12-20) 0.999, 0.998, 1.000, 1.000.
"""

from __future__ import annotations

import os
import pathlib

import ml_collections

from experiments import _base

VARIANTS = ("default", "large", "abs", "delta", "smoke")
TASK = "lift"
OBS_KEYS = ("object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")


def default_hdf5(task: str = TASK) -> str:
  """EJAX_<TASK>_HDF5, else ~/.cache/ejax/data/<task>_mjx_200.hdf5 (where the docstring's command puts it)."""
  env = os.environ.get(f"EJAX_{task.upper()}_HDF5")
  return env or str(pathlib.Path("~/.cache/ejax/data").expanduser() / f"{task}_mjx_200.hdf5")


def robomimic_config(task: str, variant: str, actions: str = "delta") -> ml_collections.ConfigDict:
  """The low-dim robomimic-task config shared by lift / can / square.

  ``actions`` is the task's default action space, "delta" (robomimic's 7-D OSC_POSE deltas) or "abs" (the
  10-D goal poses beside them); the `abs` and `delta` variants choose one whatever the default, and `large`
  and `smoke` keep the task's.
  """
  if variant in ("abs", "delta"):
    actions = variant
  if actions not in ("abs", "delta"):
    raise ValueError(f"robomimic_config({task!r}): actions must be 'delta' or 'abs', got {actions!r}")
  cfg = _base.base_config()
  cfg.data.format = "robomimic_hdf5"
  cfg.data.path = default_hdf5(task)
  cfg.data.make_command = f"python -m ejax.data.generate --task {task} --num 200 --out {cfg.data.path}"
  cfg.data.obs_keys = OBS_KEYS
  cfg.data.action_key = "actions"
  cfg.data.filter_key = "mask/train"
  cfg.data.val_ratio = 0.02
  # The head's noise at inference off: these actions are OSC deltas, so a chunk's per-step sampling errors
  # add up over its executed steps. On 250 CPU episodes a 1.97 M-parameter policy scored Can 0.988 at 0
  # against 0.724 at 1, Square 0.936 against 0.392 (benchmarks/RESULTS.md); PushT's absolute targets want 1.
  cfg.model.noise_scale = 0.0
  cfg.train.steps_per_call = 10
  cfg.eval.enabled = True
  cfg.eval.env = task
  cfg.eval.num_envs = 1000
  cfg.eval.max_steps = 400
  if variant == "large":
    # PushT's backbone and the library's optimiser (experiments/_base.py: 8 x 256, 3 x 512 head, batch 1024,
    # lr 1e-4) for 1,000 epochs: a GPU config, the default until 2026-12-18, never trained on an arm task.
    cfg.train.num_epochs = 1000
  else:
    # The policy benchmarks/RESULTS.md trained on a 2-core CPU (~30 min) and evaluated on 1,000 episodes of
    # 400 steps (25-30 min): 1.97 M parameters (Can and Square: 14-D `object`), 8,000 steps at batch 64 (~25
    # epochs of 200 Can or Square demonstrations, ~105 of Lift's shorter ones), fp32: Lift 1.000, Can 0.993,
    # Square 0.935 at noise 0 (the `cpu` variant until it became the default on 2026-12-18).
    cfg.model.width = 128
    cfg.model.depth = 4
    cfg.model.head_width = 256
    cfg.model.head_depth = 3
    cfg.optim.lr = 1e-3
    cfg.train.batch_size = 64
    cfg.train.num_steps = 8000
    cfg.train.log_every = 500
    cfg.train.ckpt_every = 4000
    cfg.train.val_every = 4000
  if actions == "abs":
    # Absolute actions (Diffusion Policy's abs_action): the 10-D goal pose each delta set, which the generator
    # writes next to the deltas (ejax.data.abs_actions), evaluated in the env variant that takes them. A goal
    # does not add up over the chunk as a delta does, so the head keeps its trained noise: on 250 CPU Square
    # episodes this policy scored 0.996 at noise 1 against 0.784 at 0 (the delta policy: 0.392 / 0.936;
    # benchmarks/RESULTS.md), as PushT's absolute targets want it too.
    cfg.data.action_key = "actions_abs"
    cfg.eval.env = f"{task}_abs"
    cfg.model.noise_scale = 1.0
  if variant == "smoke":
    _base.smoke(cfg, num_steps=10)
    cfg.eval.num_envs = 2
    cfg.eval.max_steps = 8
  return cfg


def get_config(variant: str = "default") -> ml_collections.ConfigDict:
  return robomimic_config(TASK, variant)

"""How often do the recorded quaternions flip sign, and how much does a flip move a policy's chunk?

robosuite (and the MJX ports, ``envs/robomimic``) make a quaternion unique by w >= 0. A Panda gripper points
down, so the end-effector's quaternion and an upright object's quaternion in the end-effector frame
(``*_to_robot0_eef_quat``) sit near w = 0, and their sign flips whenever w crosses it: the same physical state
is recorded as q or -q. (The object's own quaternion, ``object[3:7]``, is MuJoCo's free-joint state: it does
not flip in time; a flip_frac of 0 there is expected.) The policy sees raw numbers, so it must learn that q
and -q are one state. For each
``--quat`` spec (a 4-wide x, y, z, w slice of a recorded key) this reports, on the demonstrations:

  ``flip_frac``     fraction of consecutive steps within an episode whose quaternions have a negative dot
                    product (a sign flip, or a turn of more than 180 degrees in one step, which an arm at
                    20 Hz does not make);
  ``abs_w_median``  median |w|;

and for each ``--ckpt``, at every ``--every``-th step of the first ``--demos`` demonstrations (the observation
history ending there, as the policy sees it in evaluation), the noise-0 chunk's RMS change over its executed
steps, in normalised action units, when the quaternion is negated in the whole history (``negate_all``) or
in its last step only (``negate_last``, what a flip between two steps looks like), against the chunk's RMS
distance to the demonstration's own (``policy_vs_demo``, the policy's error as a yardstick). A policy whose
observation specs read the quaternion through ``rot6d(...)`` (``ejax.data.obs_spec``) is unchanged by
construction (0).

  python benchmarks/quat_sign.py --ckpt RUN [--ckpt RUN2 ...] --out quat_sign.json
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from ejax import policy as policy_lib
from ejax.data import normalize, obs_spec, robomimic_hdf5, sequence

ROBOMIMIC_QUATS = ("object[3:7]", "object[10:14]", "robot0_eef_quat")  # Can / Square's `object` layout


def quat_part(raw_x___F: np.ndarray, spec: obs_spec.Spec) -> np.ndarray:
  """The (..., 4) quaternion a spec selects from a key's (..., F) flat features."""
  q = raw_x___F[..., spec.feature_slice]
  if q.shape[-1] != 4:
    raise ValueError(f"--quat {spec}: selects {q.shape[-1]} features, a quaternion has 4")
  return q


def flips(q_Tx4: np.ndarray, episode_ends_E: np.ndarray) -> dict:
  """``flip_frac`` and ``abs_w_median`` over a dataset's steps (pairs across episode boundaries left out)."""
  dot_T = np.sum(q_Tx4[1:] * q_Tx4[:-1], axis=-1)
  same_episode = np.ones(len(dot_T), bool)
  same_episode[np.asarray(episode_ends_E)[:-1] - 1] = False  # pair (end - 1, end) spans two episodes
  return {"flip_frac": float(np.mean(dot_T[same_episode] < 0)),
          "abs_w_median": float(np.median(np.abs(q_Tx4[:, 3])))}


def raw_windows(ds, names, to: int, horizon: int, every: int, max_demos: int):
  """({name: (S, To, F)} flat recorded features, (S, H, A) recorded chunks) at every ``every``-th step of
  the first ``max_demos`` episodes, padded at the edges as the training windows are."""
  win_SxH = sequence.state_windows(ds.episode_ends, horizon, to, every, max_demos)
  raw = {n: np.asarray(ds.data[f"obs/{n}"], np.float32) for n in names}
  raw = {n: x.reshape(len(x), -1)[win_SxH[:, :to]] for n, x in raw.items()}
  return raw, np.asarray(ds.data["actions"], np.float32)[win_SxH]


def negated(raw: dict, spec: obs_spec.Spec, steps: slice) -> dict:
  """A copy of the windows with the spec's quaternion negated at the history's ``steps``."""
  x = raw[spec.name].copy()
  cols = np.arange(x.shape[-1])[spec.feature_slice]
  x[:, steps, cols[0]:cols[-1] + 1] *= -1
  return raw | {spec.name: x}


def sensitivity(pol, params, raw: dict, demo_SxHxA: np.ndarray, quats, batch: int = 256) -> dict:
  start, ta = pol.obs_horizon - 1, pol.n_action_steps
  zero = dataclasses.replace(pol, noise_scale=0.0)

  @jax.jit
  def chunk(params, obs_BxTxO):
    a = zero.sample_chunk(params, obs_BxTxO, jax.random.PRNGKey(0))[0]
    return normalize.normalize(a, pol.stats["action"])[:, start:start + ta]

  def run(r):
    obs_SxTxO = obs_spec.select(r, pol.obs_keys, batch_ndim=2)
    return np.concatenate([np.asarray(chunk(params, jnp.asarray(obs_SxTxO[i:i + batch])))
                           for i in range(0, len(obs_SxTxO), batch)])

  def rms_S(a, b):
    return np.sqrt(np.mean((a - b) ** 2, axis=(1, 2)))

  base = run(raw)
  demo = np.asarray(normalize.normalize(jnp.asarray(demo_SxHxA), pol.stats["action"]))[:, start:start + ta]
  q = lambda x: {"median": float(np.median(x)), "p90": float(np.quantile(x, 0.9))}  # noqa: E731
  out = {"policy_vs_demo": q(rms_S(base, demo))}
  for spec in quats:
    for name, steps in (("negate_all", slice(None)), ("negate_last", slice(-1, None))):
      out.setdefault(str(spec), {})[name] = q(rms_S(run(negated(raw, spec, steps)), base))
  return out


def main(argv=None) -> int:
  from ejax import report
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("--ckpt", action="append", required=True, help="run directory (repeatable)")
  ap.add_argument("--hdf5", help="demonstrations (default: the first checkpoint's data.path)")
  ap.add_argument("--quat", action="append", help=f"x, y, z, w slice spec (default: {ROBOMIMIC_QUATS})")
  ap.add_argument("--every", type=int, default=5, help="a state every N steps of a demonstration")
  ap.add_argument("--demos", type=int, default=60, help="first N demonstrations of the train mask")
  ap.add_argument("--out", type=pathlib.Path, required=True)
  started = report.git_commit()  # the commit this run started from
  args = ap.parse_args(argv)
  quats = obs_spec.parse_all(tuple(args.quat or ROBOMIMIC_QUATS))
  loaded = [policy_lib.load(c) for c in args.ckpt]
  data = loaded[0][2]["config"]["data"]
  path = args.hdf5 or data["path"]
  policy_keys = [k for pol, _, _ in loaded for k in obs_spec.names(pol.obs_keys)]
  names = list(dict.fromkeys(obs_spec.names(quats) + policy_keys))
  ds = robomimic_hdf5.read(path, names, action_key=data["action_key"], filter_key=data["filter_key"] or None)
  rows = []
  for spec in quats:
    flat = np.asarray(ds.data[f"obs/{spec.name}"], np.float32)
    rows.append({"quat": str(spec), **flips(quat_part(flat.reshape(len(flat), -1), spec), ds.episode_ends)})
    print(f"{spec}: flips between {rows[-1]['flip_frac']:.3f} of consecutive steps, median |w| "
          f"{rows[-1]['abs_w_median']:.4f}", file=sys.stderr)
  runs = {}
  for ckpt, (pol, params, rec) in zip(args.ckpt, loaded):
    if rec["config"]["data"]["action_key"] != data["action_key"]:
      ds_c = robomimic_hdf5.read(path, names, action_key=rec["config"]["data"]["action_key"],
                                 filter_key=data["filter_key"] or None)
    else:
      ds_c = ds
    raw, demo = raw_windows(ds_c, names, pol.obs_horizon, pol.horizon, args.every, args.demos)
    t0 = time.time()
    runs[ckpt] = {"obs_keys": list(pol.obs_keys), "action_key": rec["config"]["data"]["action_key"],
                  "step": rec["step"], "states": len(demo),
                  **sensitivity(pol, params, raw, demo, quats), "seconds": round(time.time() - t0, 1)}
    r = runs[ckpt]
    print(f"{ckpt}: policy vs demo {r['policy_vs_demo']['median']:.3f} (median RMS, normalised)",
          file=sys.stderr)
    for spec in quats:
      a, last = r[str(spec)]["negate_all"], r[str(spec)]["negate_last"]
      print(f"  {spec}: negate all {a['median']:.3f} (p90 {a['p90']:.3f}), last step {last['median']:.3f} "
            f"(p90 {last['p90']:.3f})", file=sys.stderr)
  report.write_benchmark(str(args.out), rows, "benchmarks/quat_sign.py",
                         list(sys.argv[1:] if argv is None else argv), commit=started,
                         runs=runs, hdf5=path, every=args.every, demos=args.demos)
  return 0


if __name__ == "__main__":
  raise SystemExit(main())

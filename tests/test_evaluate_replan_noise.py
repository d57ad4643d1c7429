"""``make_rollout``'s ``replan_noise``: fresh draws at every re-plan, or each episode's first draw held for
the whole episode (``python -m ejax.evaluate --replan-noise fresh held``), on a toy env whose actions are
the act function's random draws."""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ejax import evaluate


class State(NamedTuple):
  obs: dict
  reward: jax.Array
  done: jax.Array


class ToyEnv:
  """A point that moves by each action; its state is its position."""

  def reset_to(self, init_D):
    return State({"state": init_D}, jnp.zeros(()), jnp.zeros((), bool))

  def step(self, state, act_A):
    return State({"state": state.obs["state"] + act_A}, jnp.zeros(()), jnp.zeros((), bool))

  def episode_results(self, state):
    return {"final": state.obs["state"]}


def noise_act(params, obs_hist_NxTxO, key):
  """(N, Ta = 4, A = 2) actions that are the key's draws: episode i's row of the batch."""
  del params
  return jax.random.uniform(key, (obs_hist_NxTxO.shape[0], 4, 2))


def rollout_actions(replan_noise: str):
  rollout = evaluate.make_rollout(ToyEnv(), noise_act, lambda obs: obs["state"], obs_horizon=2,
                                  n_action_steps=4, max_steps=12, record=3, replan_noise=replan_noise)
  _, trace = jax.jit(rollout)(None, jnp.zeros((3, 2)), jax.random.key(0))
  return np.asarray(trace["action"]).reshape(3, 4, 3, 2)  # (rounds, Ta, episodes, A)


def test_held_noise_repeats_each_episode_s_draw_at_every_replan():
  held = rollout_actions("held")
  for r in (1, 2):
    np.testing.assert_array_equal(held[r], held[0])  # every round: the first round's draw
  assert not np.allclose(held[0, :, 0], held[0, :, 1])  # episodes still differ from each other
  fresh = rollout_actions("fresh")
  assert not np.allclose(fresh[1], fresh[0]) and not np.allclose(fresh[2], fresh[1])


def test_an_unknown_replan_noise_names_the_valid_ones():
  with pytest.raises(ValueError, match="valid: \\('fresh', 'held'\\)"):
    evaluate.make_rollout(ToyEnv(), noise_act, lambda obs: obs["state"], 2, 4, 12, replan_noise="once")

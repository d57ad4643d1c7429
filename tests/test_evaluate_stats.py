"""The evaluation summary's intervals: Wilson for success, normal for scores, inside the possible range."""

import math

import numpy as np

from ejax import evaluate


def test_normal_interval_by_hand_and_clipped_to_the_unit_range():
  x = np.asarray([0.2, 0.4, 0.6, 0.8])
  half = 1.96 * np.std(x, ddof=1) / 2  # sqrt(n) = 2
  np.testing.assert_allclose(evaluate.confidence_interval(x), (0.5 - half, 0.5 + half))
  lo, hi = evaluate.confidence_interval(np.asarray([0.0, 0.0, 0.0, 0.3]))  # normal: -0.072 .. 0.222
  assert lo == 0.0 and math.isclose(hi, 0.075 + 1.96 * 0.15 / 2)
  lo, hi = evaluate.confidence_interval(np.asarray([-1.0, 1.0]))  # not a score: no clipping
  assert lo < -1.0 and hi > 1.0


def test_wilson_interval_for_zero_successes_is_not_degenerate():
  lo, hi = evaluate.confidence_interval(np.zeros(8))
  assert lo == 0.0 and math.isclose(hi, 1.96 ** 2 / (8 + 1.96 ** 2))  # (z^2/n) / (1 + z^2/n)

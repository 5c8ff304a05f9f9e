"""compare's block statistics of a noisy series keep its constraints apart (the groove's
two forces, m = 2, under the paper-realistic encoders raised a reshape ValueError)."""

import numpy as np

from sensorless.compare import _blocks


def test_blocks_of_two_constraints_are_the_blocks_of_each():
    t = np.arange(12000) * 1e-3
    rng = np.random.default_rng(0)
    y = np.column_stack([np.sin(t), 2.0 + np.cos(t)]) + 0.01 * rng.standard_normal((len(t), 2))
    centres, low, mean, high = _blocks(t, y)
    assert low.shape == mean.shape == high.shape == (len(centres), 2)
    for c in range(2):
        one = _blocks(t, y[:, c])
        np.testing.assert_array_equal(one[0], centres)
        np.testing.assert_array_equal(one[1], low[:, c])  # min and max: exactly
        np.testing.assert_array_equal(one[3], high[:, c])
        # the mean to round-off: numpy sums a strided column in another order
        np.testing.assert_allclose(one[2], mean[:, c], rtol=1e-13, atol=1e-15)
    assert np.all(low <= mean) and np.all(mean <= high)

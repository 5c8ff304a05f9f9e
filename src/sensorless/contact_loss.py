"""A contact-loss indicator from what the controller measures (issue 16 item 3).

A sensorless controller cannot see intermittent contact in lam_hat: the observer's force
estimate is a low-pass view (its poles, 50 rad/s in the paper) of a force that chatters at
the contact's own frequency. What the encoders do see is the tool bouncing normal to the
surface. The indicator: the normal coordinate of the tool from the measured angles,
phi_k = phi(FK(y_k)) (eq. 45; on a URDF arm phi of the 3-D surface at the tool point), its
second difference a_k = (phi_{k+1} - 2 phi_k + phi_{k-1}) / T^2 (the estimated normal
acceleration, known one sample late), and its RMS
over the trailing `window` samples; contact is flagged as intermittent where the RMS
exceeds `threshold` (m/s^2). On a tool that stays on the surface a_k is the surface's
curvature seen by the path (zero on a line) plus integration noise.

Default threshold 0.01 m/s^2: about 100 x the largest RMS (p99, 1.1e-4 m/s^2) on the
frictionless MuJoCo run of paper-fig2-3, where the tool never leaves the surface - chosen
from the run without contact loss, not from the one it is scored on. Limits, stated
honestly: with quantised or noisy encoders (paper-realistic's 1.6e-5 rad counts) the
second difference of the raw samples is dominated by the quantisation (~10 m/s^2), so
the indicator as it stands needs ideal or finely resolved encoders; it flags windows, not
instants.
"""

from __future__ import annotations

import numpy as np

WINDOW = 20  # samples (20 ms at 1 kHz: a few periods of the chatter)
THRESHOLD = 0.01  # m/s^2 RMS normal acceleration


def normal_acceleration(robot, surface, y, control_period) -> np.ndarray:
    """a_k from the measured angles y (K, n); a_0 = 0 and a_{K-1} = 0 (not yet known)."""
    if getattr(robot, "spatial", False):  # a URDF arm on a 3-D surface: phi of the tool point
        phi = np.array([surface.phi(robot.tool_pose(q)[:3]) for q in np.asarray(y, float)])
    else:
        phi = np.array([surface.phi(*robot.fk(q)[:2]) for q in np.asarray(y, float)])
    a = np.zeros(len(phi))
    a[1:-1] = (phi[2:] - 2.0 * phi[1:-1] + phi[:-2]) / control_period**2
    return a


def trailing_rms(a, window=WINDOW) -> np.ndarray:
    """RMS of a over the trailing `window` samples (fewer at the start)."""
    csum = np.concatenate([[0.0], np.cumsum(np.asarray(a, float) ** 2)])
    k = np.arange(1, len(a) + 1)
    start = np.maximum(0, k - window)
    return np.sqrt((csum[k] - csum[start]) / (k - start))


def indicator(robot, surface, y, control_period, window=WINDOW, threshold=THRESHOLD):
    """True at instant k where contact is flagged as lost/intermittent over the trailing
    window (from the measured angles only)."""
    return trailing_rms(normal_acceleration(robot, surface, y, control_period), window) > threshold


def score(flags, touching, window=WINDOW, steady=100) -> dict:
    """Detection rate and false-alarm rate against truth: a trailing window is 'lost' if
    the tool was off the surface at any of its instants (truth, for scoring only).

    Also the false-alarm rate over steady contact only: windows with no loss within
    `steady` samples either side (away from the chatter episodes).
    """
    lost = np.asarray(~np.asarray(touching, bool), float)
    csum = np.concatenate([[0.0], np.cumsum(lost)])
    count = len(lost)
    k = np.arange(1, count + 1)
    truth = (csum[k] - csum[np.maximum(0, k - window)]) > 0
    near = (csum[np.minimum(count, k + steady)] - csum[np.maximum(0, k - window - steady)]) > 0
    flags = np.asarray(flags, bool)

    def rate(mask):
        return float(flags[mask].mean()) if mask.any() else float("nan")

    return {"windows_lost": int(truth.sum()), "windows_in_contact": int((~truth).sum()),
            "windows_in_steady_contact": int((~near).sum()),
            "detection_rate": rate(truth), "false_alarm_rate": rate(~truth),
            "false_alarm_rate_steady_contact": rate(~near)}

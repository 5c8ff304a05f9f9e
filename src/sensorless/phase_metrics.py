"""Figures of a task of phases (`sensorless.phases`) from a Result: pure functions.

The controller switched on its estimates alone; here the truth (lam, phi: logged for
scoring only) says how well: when the tool really touched, how late the touch was
confirmed, the peak force of the impact and the press, whether the tool lifted off before
`leave`, how the force settled, and how `leave` left the surface.
"""

from __future__ import annotations

import math

import numpy as np

from .phases import APPROACH, LEAVE, PRESS, SLIDE, TOUCH, NAMES


def _first(mask) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if idx.size else None


def switch_steps(phase) -> dict:
    """{phase name: the first sample of the phase} (the phases the run entered)."""
    phase = np.asarray(phase)
    return {name: _first(phase == code) for code, name in enumerate(NAMES)
            if _first(phase == code) is not None}


def torque_steps(result) -> dict:
    """The largest change of the commanded torque from one sample to the next at the
    switches into press, slide, leave's retreat and done, and its largest change anywhere
    else over the run (N m, max over joints): the bumplessness of the switches."""
    tau = np.asarray(result.tau)
    step = np.max(np.abs(np.diff(tau, axis=0)), axis=1)  # step[k] = tau_{k+1} - tau_k
    codes = np.asarray(result.phase)
    switches = np.flatnonzero(codes[1:] != codes[:-1])  # the sample before a switch
    # the leave's switch from the force ramp to the retreat (force loop off): lam_des is 0
    leave = np.flatnonzero(codes == LEAVE)
    at = set(int(k) for k in switches)
    if leave.size:
        ramp_end = _first((np.asarray(result.lam_des) == 0.0) & (codes == LEAVE))
        if ramp_end:
            at.add(ramp_end - 1)
    at = sorted(k for k in at if 0 <= k < len(step))
    elsewhere = np.ones(len(step), bool)
    for k in at:
        elsewhere[max(0, k - 1):k + 2] = False
    return {"at_switches": float(np.max(step[at])) if at else 0.0,
            "elsewhere": float(np.max(step[elsewhere])) if elsewhere.any() else 0.0}


def phase_figures(result, settle: float = 0.5) -> dict:
    """The targets' figures of one run (None where the run never got there).

    first_contact_s: the first sample with lam > 0 (truth); touch_s: the first sample of
    the touch phase that led to press (the first contact sample the detector flagged);
    confirmed_s: the sample that confirmed it (touch_s + touch_samples - 1 samples: the
    machine confirms on the touch_samples-th contact sample in a row); detection_ms:
    confirmed - first contact; false_touch: a touch phase began before the first contact;
    peak_force: max lam from the first contact to the end of press (N); lift_off_samples:
    samples with lam == 0 from confirmation to the start of leave; force_error_settled:
    max |lam - lam_des| from `settle` s after confirmation to the start of leave (N);
    min_slide_force: min lam over the slide (N); leave_ms: from leave's start to the first
    sample from which lam stays 0 and phi > 0 (the tool off the real surface); leave_shift_mm:
    the largest tangential displacement of the tool point over the leave from where it was
    at leave's start (along the real surface's tangent), mm, retreat included;
    leave_jump_mm: the same up to the sample leave_ms names (the tool leaving the surface).
    """
    T = float(result.t[1] - result.t[0])
    codes = np.asarray(result.phase)
    lam = np.asarray(result.lam)
    phi = np.asarray(result.phi)
    steps = switch_steps(codes)
    contact = _first(lam > 0.0)
    pressed = steps.get("press")
    touch = confirmed = None
    if pressed is not None:
        touch = pressed  # the start of the touch phase just before press
        while touch > 0 and codes[touch - 1] == TOUCH:
            touch -= 1
        confirmed = touch + int(result.scenario.controller.touch_samples) - 1
    first_touch = steps.get("touch")
    figures = {
        "first_contact_s": None if contact is None else contact * T,
        "touch_s": None if touch is None else touch * T,
        "confirmed_s": None if confirmed is None else confirmed * T,
        "detection_ms": (None if contact is None or confirmed is None
                         else (confirmed - contact) * T * 1e3),
        "false_touch": bool(first_touch is not None and (contact is None or first_touch < contact)),
    }
    slide, leave = steps.get("slide"), steps.get("leave")
    if contact is not None:
        end = slide if slide is not None else len(lam)
        figures["peak_force"] = float(np.max(lam[contact:end]))
    if confirmed is not None:
        end = leave if leave is not None else len(lam)
        figures["lift_off_samples"] = int(np.sum(lam[confirmed:end] <= 0.0))
        start = confirmed + int(round(settle / T))
        if start < end:
            err = np.abs(lam[start:end] - np.asarray(result.lam_des)[start:end])
            figures["force_error_settled"] = float(np.max(err))
    if slide is not None:
        end = leave if leave is not None else len(lam)
        figures["min_slide_force"] = float(np.min(lam[slide:end]))
    if leave is not None:
        off = (lam[leave:] <= 0.0) & (phi[leave:] > 0.0)
        # the first sample from which the tool stays off
        stays = np.flatnonzero(~off)
        first_off = (int(stays[-1]) + 1) if stays.size else 0
        figures["leave_ms"] = (first_off * T * 1e3) if first_off < len(off) else None
        if getattr(result, "spatial", False):  # the shift normal to the real surface's normal
            p = np.column_stack([result.x, result.y, result.z])[leave:]
            normal = _spatial_normal(result.scenario, p[0])
            shift = np.linalg.norm((p - p[0]) - np.outer((p - p[0]) @ normal, normal), axis=1)
        else:
            tangent = _tangent(result.scenario)
            p = np.column_stack([result.x, result.y])[leave:]
            shift = np.abs((p - p[0]) @ tangent)
        figures["leave_shift_mm"] = float(np.max(shift) * 1e3)
        if first_off < len(off):  # up to the sample the tool is off for good
            figures["leave_jump_mm"] = float(np.max(shift[:first_off + 1]) * 1e3)
    return figures


def _spatial_normal(scenario, point) -> np.ndarray:
    """The unit normal of the real (the plant's) 3-D surface at the point nearest `point`."""
    config = scenario.surface
    if getattr(config, "kind", "") == "plane" and not getattr(config, "tilt_error_deg", 0.0):
        normal = np.asarray(config.normal, float)
        return normal / np.linalg.norm(normal)
    real = getattr(config, "real_surface", lambda: None)() or config.build()
    return real.gradient(point)


def _tangent(scenario) -> np.ndarray:
    angle = math.radians(getattr(scenario.surface, "angle_deg", 0.0)
                         + getattr(scenario.surface, "tilt_error_deg", 0.0))
    return np.array([math.cos(angle), math.sin(angle)])


__all__ = ["phase_figures", "switch_steps", "torque_steps", "APPROACH", "PRESS", "SLIDE"]

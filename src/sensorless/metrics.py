"""Pure functions Result -> numbers: the error windows of spec §9 and run summaries."""

from __future__ import annotations

import numpy as np

from . import loop  # the column layout of the streamed statistics

# Time windows of spec §9, s: observer start-up, before the change, the second after it,
# until the eq. (47) switch, and the rest (which contains its 0.49 N step).
SPEC_WINDOWS = ((0.0, 0.5), (0.5, 2.5), (2.5, 3.5), (3.5, 6.0), (6.0, 10.0))

# What an independent prototype reached per window (spec §9): (lam err N, lam_hat err N,
# tip error mm, phi error deg), observer model `true`, parameter change at 2.5 s.
SPEC_REFERENCE = {
    (0.0, 0.5): (4.5, 13.8, 0.10, 0.12),
    (0.5, 2.5): (0.12, 0.12, 0.02, 0.002),
    (2.5, 3.5): (2.4, 0.87, 0.60, 0.06),
    (3.5, 6.0): (0.07, 0.09, 0.31, 0.009),
    (6.0, 10.0): (0.41, 0.99, 0.14, 0.015),
}


def errors(result):
    """Time series of the tracking and estimation errors (N, N, m, rad, rad/s)."""
    return {
        "force_tracking": result.lam - result.lam_des,
        "force_estimation": result.lam_hat - result.lam,
        "tip_position": (np.hypot(result.x - result.x_des, result.y - result.y_des)
                         if getattr(result, "z", None) is None else
                         np.sqrt((result.x - result.x_des) ** 2 + (result.y - result.y_des) ** 2
                                 + (result.z - result.z_des) ** 2)),
        "orientation": result.phi_tool - result.phi_tool_des,
        "velocity_estimation": np.linalg.norm(result.qd_hat - result.qd, axis=1),
    }


def _squares(v):
    """Per-sample squares; for m > 1 constraints (v (K, m)) the squared Euclidean norm of
    the per-constraint vector, as the loop streams it (loop.accumulate)."""
    return v ** 2 if np.ndim(v) == 1 else np.sum(v ** 2, axis=1)


def constraint_sums(v):
    """Per-sample values; for m > 1 constraints their sum over the constraints."""
    return v if np.ndim(v) == 1 else np.sum(v, axis=1)


def _reaches(time, end_time) -> bool:
    """time >= end_time, the run's last sample time, up to the round-off of k T."""
    return time >= end_time - 1e-9 * max(1.0, abs(end_time))


def _starts_at_the_end(i, start, end_time) -> bool:
    """Whether window i (not the first) starts at or after the run's last sample: it would
    hold that one sample only (a 6 s run's 6.0-6.0 window), which the window before it,
    ending there, already includes; such a window is left out of the tables."""
    return i > 0 and _reaches(start, end_time)


def _mask(t, start, end, last):
    # the last window includes its end point (t = duration)
    return (t >= start) & ((t < end) | (last & (t <= end)))


def window_metrics(result, start, end, *, last=False) -> dict:
    """Maxima and RMS of the errors for start <= t < end (end included if `last`).

    m > 1 constraints: force maxima over the constraints too, RMS of the Euclidean norm of
    the per-constraint error vector and the mean of its sum (the loop's streamed form)."""
    m = _mask(result.t, start, end, last)
    if not np.any(m):
        return {"start": start, "end": end, "samples": 0}
    e = errors(result)
    rms = lambda v: float(np.sqrt(np.mean(_squares(v[m]))))  # noqa: E731
    return {
        "start": start,
        "end": end,
        "samples": int(m.sum()),
        "max_abs_force_tracking_N": float(np.max(np.abs(e["force_tracking"][m]))),
        "rms_force_tracking_N": rms(e["force_tracking"]),
        "max_abs_force_estimation_N": float(np.max(np.abs(e["force_estimation"][m]))),
        "rms_force_estimation_N": rms(e["force_estimation"]),
        "mean_force_estimation_N": float(np.mean(constraint_sums(e["force_estimation"][m]))),
        "max_tip_position_error_mm": 1e3 * float(np.max(e["tip_position"][m])),
        "max_abs_orientation_error_deg": float(np.degrees(np.max(np.abs(e["orientation"][m])))),
        "rms_velocity_estimation_rad_s": rms(e["velocity_estimation"]),
        "min_lam_N": float(np.min(result.lam[m])),
    }


def window_table(result, windows=SPEC_WINDOWS) -> list[dict]:
    """The error figures of each time window, clipped to the run's duration.

    Parameters
    ----------
    result : Result
        A run.
    windows : sequence of (float, float), optional
        (start, end) in s, start <= t < end (the last window includes its end); default
        the spec's windows 0-0.5, 0.5-2.5, 2.5-3.5, 3.5-6 and 6-10 s.

    Returns
    -------
    list of dict
        Per window its ``window``, ``start``, ``end``, ``samples`` and the figures of
        ``metrics.DEFINITIONS`` (N, mm, degrees, rad/s, N m).
    """
    end_time = float(result.t[-1]) if len(result.t) else 0.0
    rows = []
    for i, (start, end) in enumerate(windows):
        if start > end_time or _starts_at_the_end(i, start, end_time):
            break
        last = i == len(windows) - 1 or _reaches(end, end_time)
        row = window_metrics(result, start, end_time if last and _reaches(end, end_time)
                             else end, last=last)
        row["window"] = (start, end)
        rows.append(row)
    return rows


def from_streamed(stats, windows=SPEC_WINDOWS, *, end_time) -> list[dict]:
    """`window_table`'s rows from the loop's streamed statistics, without the time series.

    stats: (W, loop.N_STATS) per-window sums and extremes as the closed loop accumulates
    them (Result.streamed, or a batch run's); its row i belongs to windows[i] (extra rows,
    like the whole-run row the loop appends, are ignored). end_time: the last sample's
    time, s. The same keys and values as window_table (sums taken in a different order,
    so equal to round-off), plus the streamed-only figures max_abs_torque_Nm (the largest
    abs(tau_j) of any single joint), rms_torque_Nm (RMS of the Euclidean norm of the torque
    vector, which can exceed the former), max_abs_constraint_m and saturated_samples.
    """
    rows = []
    for i, (start, end) in enumerate(windows):
        if start > end_time or _starts_at_the_end(i, start, end_time):
            break
        s = stats[i]
        count = int(s[loop.STAT_COUNT])
        row = {"start": start, "end": min(end, end_time), "samples": count}
        if count:
            row.update({
                "max_abs_force_tracking_N": float(s[loop.STAT_MAX_FORCE_TRACKING]),
                "rms_force_tracking_N": float(np.sqrt(s[loop.STAT_SSQ_FORCE_TRACKING] / count)),
                "max_abs_force_estimation_N": float(s[loop.STAT_MAX_FORCE_ESTIMATION]),
                "rms_force_estimation_N": float(np.sqrt(s[loop.STAT_SSQ_FORCE_ESTIMATION] / count)),
                "mean_force_estimation_N": float(s[loop.STAT_SUM_FORCE_ESTIMATION] / count),
                "max_tip_position_error_mm": 1e3 * float(s[loop.STAT_MAX_TIP]),
                "max_abs_orientation_error_deg": float(np.degrees(s[loop.STAT_MAX_ORIENTATION])),
                "rms_velocity_estimation_rad_s": float(np.sqrt(s[loop.STAT_SSQ_VELOCITY] / count)),
                "min_lam_N": float(s[loop.STAT_MIN_LAM]),
                "max_abs_torque_Nm": float(s[loop.STAT_MAX_TORQUE]),
                "rms_torque_Nm": float(np.sqrt(s[loop.STAT_SSQ_TORQUE] / count)),
                "max_abs_constraint_m": float(s[loop.STAT_MAX_CONSTRAINT]),
                "saturated_samples": int(s[loop.STAT_SATURATED]),
            })
        row["window"] = (start, end)
        rows.append(row)
    return rows


def summary(result) -> dict:
    """Whole-run figures: constraint drift, contact, and the run's identity."""
    sc = result.scenario
    return {
        "scenario": sc.name,
        "complete": result.complete,
        "status": result.status,
        "observer": sc.observer.settings(),
        "controller": sc.controller.kind,
        "parameter_change_time": sc.plant.parameter_change.time,
        "max_abs_constraint_m": float(np.max(np.abs(result.phi))) if len(result.t) else None,
        "in_contact_throughout": bool(np.all(result.lam > 0)) if len(result.t) else None,
        "min_lam_N": float(np.min(result.lam)) if len(result.t) else None,
        "windows": window_table(result),
        **_phase_summary(result),
    }


def _phase_summary(result) -> dict:
    """A task of phases (result.phase): its switch times and targets' figures
    (`phase_metrics.phase_figures`); nothing for other runs."""
    if getattr(result, "phase", None) is None or not len(result.t):
        return {}
    from .phase_metrics import phase_figures
    from .phases import switch_times

    step = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0
    return {"phases": [{"phase": name, "start_s": start}
                       for name, start in switch_times(result.phase, step)],
            "phase_figures": phase_figures(result)}


def per_constraint_maxima(result, windows=SPEC_WINDOWS) -> list:
    """For window_table's rows (same windows, clipping and end points): per constraint r
    the largest abs(lam_r - lam_des_r) and abs(lam_hat_r - lam_r), N, as (tracking (m,),
    estimation (m,)); None for a window without samples."""
    e = errors(result)
    track = np.reshape(np.abs(e["force_tracking"]), (len(result.t), -1))
    est = np.reshape(np.abs(e["force_estimation"]), (len(result.t), -1))
    end_time = float(result.t[-1]) if len(result.t) else 0.0
    out = []
    for i, (start, end) in enumerate(windows):
        if start > end_time or _starts_at_the_end(i, start, end_time):
            break
        last = i == len(windows) - 1 or _reaches(end, end_time)
        m = _mask(result.t, start, end_time if last and _reaches(end, end_time) else end, last)
        out.append((np.max(track[m], axis=0), np.max(est[m], axis=0)) if np.any(m) else None)
    return out


def table_legend(result) -> str:
    """What format_table's columns are, for this run (planar or spatial, m constraints)."""
    if not getattr(result, "spatial", False):
        return ("tip err: Euclidean distance of the tool point (x, y) from (x_des, y_des); "
                "phi err: phi_tool - phi_tool_des")
    text = ("tip err: Euclidean distance of the tool point (x, y, z) from (x_des, y_des, "
            "z_des); orient err: the rotation angle of R_des^T R (tool frame against its "
            "desired orientation)")
    m = 1 if np.ndim(result.lam) == 1 else np.shape(result.lam)[1]
    if m > 1:
        order = " / ".join(f"lam{r}" for r in range(1, m + 1))
        text += (f"; m = {m} constraints: the force columns give each constraint's "
                 f"largest error, {order}")
    return text


def format_table(result, reference=None) -> str:
    """The window table of spec §9 as aligned text, as ``sensorless run`` prints it.

    Per time window the largest force-tracking error abs(lam - lam_des), force-estimation
    error abs(lam_hat - lam), tool-point error and orientation error, then a legend of the
    definitions. A spatial run's last column is the orientation error's rotation angle;
    with m > 1 constraints each force column lists the constraints' maxima.

    Parameters
    ----------
    result : Result
        A run.
    reference : dict, optional
        Window -> 4 figures, like ``SPEC_REFERENCE``: printed in parentheses beside ours.

    Returns
    -------
    str
        The table, one line per window with samples, and the legend.
    """
    reference = reference or {}
    m = 1 if np.ndim(result.lam) == 1 else np.shape(result.lam)[1]
    angle = "max orient err deg" if getattr(result, "spatial", False) else "max|phi err| deg"
    force_width, angle_width = max(19, 8 * m - 3), max(17, len(angle))
    head = (f"{'window [s]':>11} | {'max|lam-lam_des| N':>{force_width}} | "
            f"{'max|lam_hat-lam| N':>{force_width}} | "
            f"{'max tip err mm':>15} | {angle:>{angle_width}}")
    lines = [head, "-" * len(head)]
    for row, per in zip(window_table(result), per_constraint_maxima(result)):
        if not row["samples"]:
            continue
        ref = reference.get(row["window"])

        def cell(key, i, fmt):
            return f"{row[key]:{fmt}}" + (f" ({ref[i]:g})" if ref else "")

        if m > 1:
            tracking, estimation = (" / ".join(f"{v:.3f}" for v in values) for values in per)
        else:
            tracking = cell("max_abs_force_tracking_N", 0, ".3f")
            estimation = cell("max_abs_force_estimation_N", 1, ".3f")
        lines.append(
            f"{row['start']:>4.1f}-{row['end']:<6.1f} | "
            f"{tracking:>{force_width}} | {estimation:>{force_width}} | "
            f"{cell('max_tip_position_error_mm', 2, '.3f'):>15} | "
            f"{cell('max_abs_orientation_error_deg', 3, '.4f'):>{angle_width}}")
    lines.append(table_legend(result))
    return "\n".join(lines)


def contact_intervals(result) -> list[dict]:
    """The intervals in which the tool has lost contact (lam <= 0), in time order.

    Each is a dict: start (s, first sample without contact), end (s, first sample back in
    contact, or the last sample if the run ends without contact), samples, and
    max_gap_mm, the largest phi (the tool's distance from the surface, mm) in it. On the
    compliant surface lam == 0 there and max_gap_mm > 0 means the tool left the surface;
    on the rigid bilateral surface lam < 0 means the surface pulls: the tool would lift off.
    The sample at t = 0 is not counted: the compliant contact starts on the surface,
    unloaded (lam = 0), which is the start-up transient, not a lift-off. With m > 1
    constraints a sample counts when any lam_r <= 0, and max_gap_mm is over all phi_r.
    """
    lost = np.asarray(result.lam) <= 0.0
    if lost.ndim > 1:  # m > 1 constraints: a sample loses contact when any of them does
        lost = np.any(lost, axis=1)
    lost[:1] = False
    if not np.any(lost):
        return []
    edges = np.diff(np.concatenate([[0], lost.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)  # stop exclusive
    t = np.asarray(result.t)
    return [{"start": float(t[a]), "end": float(t[min(b, len(t) - 1)]), "samples": int(b - a),
             "max_gap_mm": 1e3 * float(np.max(np.asarray(result.phi)[a:b]))}
            for a, b in zip(starts, stops)]


def lift_off_report(result, max_listed=5) -> str:
    """One line on contact: '' if kept throughout, else the lift-off intervals."""
    intervals = contact_intervals(result)
    if not intervals:
        return ""
    rigid = result.scenario.plant.contact.model == "rigid"
    total = sum(i["samples"] for i in intervals) * float(result.scenario.control_period)
    listed = ", ".join(f"{i['start']:.3f}-{i['end']:.3f} s (max gap {i['max_gap_mm']:.3g} mm)"
                       for i in intervals[:max_listed])
    more = f" and {len(intervals) - max_listed} more" if len(intervals) > max_listed else ""
    what = ("the rigid surface pulled the tool (lam <= 0: it would lift off)" if rigid
            else "contact lost (lam = 0)")
    return (f"lift-off: {what} {len(intervals)} time(s), {total:.3f} s in all: {listed}{more}")


# One definition per metric key, as printed beside every table that shows it (report,
# --help, docs). Tip error is the Euclidean distance everywhere in this package.
DEFINITIONS = {
    "max_abs_force_tracking_N": "largest abs(lam - lam_des) in the window (m > 1 "
                                "constraints: of any constraint), N",
    "rms_force_tracking_N": "root mean square of lam - lam_des over the window (m > 1: of the "
                            "Euclidean norm of the per-constraint error vector), N",
    "max_abs_force_estimation_N": "largest abs(lam_hat - lam) in the window (m > 1: of any "
                                  "constraint), N",
    "rms_force_estimation_N": "root mean square of lam_hat - lam over the window (m > 1: of "
                              "the Euclidean norm of the per-constraint error vector), N",
    "mean_force_estimation_N": "mean of lam_hat - lam over the window (the estimate's bias; "
                               "m > 1: of its sum over the constraints), N",
    "max_tip_position_error_mm": "largest Euclidean distance between the tool point and its "
                                 "desired position: (x, y) from (x_des, y_des) for a planar "
                                 "arm, (x, y, z) from (x_des, y_des, z_des) for a spatial one, mm",
    "rms_tip_position_error_mm": ("root mean square of the Euclidean distance between the tool "
                                  "point and its desired position ((x, y) planar, (x, y, z) "
                                  "spatial), mm"),
    "max_abs_orientation_error_deg": "largest abs(phi_tool - phi_tool_des) for a planar arm; "
                                     "for a spatial one the largest rotation angle of "
                                     "R_des^T R (the tool frame against its desired "
                                     "orientation), degrees",
    "rms_velocity_estimation_rad_s": "root mean square of the Euclidean norm of qd_hat - qd, rad/s",
    "min_lam_N": "smallest true contact force lam (m > 1: of any constraint; <= 0: contact "
                 "lost or pulling), N",
    "max_abs_torque_Nm": "largest abs(tau_j) of any single joint (commanded), N m",
    "rms_torque_Nm": "root mean square of the Euclidean norm of the commanded torque vector "
                     "(can exceed the per-joint maximum), N m",
    "peak_torque_Nm": "largest Euclidean norm of the commanded torque vector, N m",
    "max_abs_constraint_m": "largest abs(phi(q)), the tool's distance from the surface (m > 1: "
                            "from any of the constraints' surfaces), m",
    "saturated_samples": "number of samples in which a drive saturated",
    "samples": "number of samples in the window",
}

# The figures `comparison_metrics` reports, in table order (key, heading, unit).
COMPARISON_FIGURES = (
    ("rms_force_tracking_N", "RMS |lam - lam_des|", "N"),
    ("max_abs_force_tracking_N", "max |lam - lam_des|", "N"),
    ("rms_force_estimation_N", "RMS |lam_hat - lam|", "N"),
    ("max_abs_force_estimation_N", "max |lam_hat - lam|", "N"),
    ("rms_velocity_estimation_rad_s", "RMS ||qd_hat - qd||", "rad/s"),
    ("rms_tip_position_error_mm", "RMS tip error", "mm"),
    ("max_tip_position_error_mm", "max tip error", "mm"),
    ("max_abs_orientation_error_deg", "max |phi_tool error|", "deg"),
    ("rms_torque_Nm", "RMS ||tau||", "N m"),  # ||.||: Euclidean norm (DEFINITIONS)
    ("peak_torque_Nm", "max ||tau||", "N m"),
    ("min_lam_N", "min lam", "N"),
)


def comparison_metrics(result, start, end=np.inf) -> dict:
    """The figures of COMPARISON_FIGURES for start <= t < end (end=inf: to the run's end).

    RMS |tau| and peak |tau| are the root mean square and the largest value of the Euclidean
    norm of the commanded torque vector; the velocity error is the Euclidean norm of
    qd_hat - qd. `samples` is 0 (and the figures absent) if the run has no sample
    in the window, e.g. because it diverged before it.
    """
    t = np.asarray(result.t)
    m = (t >= start) & (t < end)
    if not np.any(m):
        return {"start": start, "end": end, "samples": 0}
    e = errors(result)
    rms = lambda v: float(np.sqrt(np.mean(_squares(v[m]))))  # noqa: E731
    tau = np.asarray(result.tau)
    return {
        "start": start,
        "end": end,
        "samples": int(m.sum()),
        "rms_force_tracking_N": rms(e["force_tracking"]),
        "max_abs_force_tracking_N": float(np.max(np.abs(e["force_tracking"][m]))),
        "rms_force_estimation_N": rms(e["force_estimation"]),
        "max_abs_force_estimation_N": float(np.max(np.abs(e["force_estimation"][m]))),
        "rms_velocity_estimation_rad_s": rms(e["velocity_estimation"]),
        "rms_tip_position_error_mm": 1e3 * rms(e["tip_position"]),
        "max_tip_position_error_mm": 1e3 * float(np.max(e["tip_position"][m])),
        "max_abs_orientation_error_deg": float(np.degrees(np.max(np.abs(e["orientation"][m])))),
        "rms_torque_Nm": float(np.sqrt(np.mean(np.sum(tau[m] ** 2, axis=1)))),
        "peak_torque_Nm": float(np.sqrt(np.max(np.sum(tau[m] ** 2, axis=1)))),
        "min_lam_N": float(np.min(np.asarray(result.lam)[m])),
    }

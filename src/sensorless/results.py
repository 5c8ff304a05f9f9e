"""The one Result type: time-major arrays, the resolved scenario, provenance, status."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .configio import dumps_scenario, load_scenario_file
from .errors import ConfigError
from .provenance import scenario_sha256
from .outdir import open_for_writing, output_folder, verify

PARTIAL = "PARTIAL"  # marker file of a partial run (its status line)


def _joints(name, n):
    return tuple(f"{name}{j + 1}" for j in range(n))


def csv_columns(n: int, n_params: int) -> tuple:
    """The columns of timeseries.csv for n joints and n_params model parameters, in order
    (SI units, radians): the original columns first (t, q, qd, qd_hat, tau, forces, tool
    pose, phi_constraint), then p_hat1.., q_des1.., tau_applied1.. appended after them so
    that readers of the original layout keep working."""
    return ("t", *_joints("q", n), *_joints("qd", n), *_joints("qd_hat", n), *_joints("tau", n),
            "lam", "lam_hat", "lam_des", "x", "y", "phi_tool", "x_des", "y_des", "phi_tool_des",
            "phi_constraint", *_joints("p_hat", n_params), *_joints("q_des", n),
            *_joints("tau_applied", n))


def spatial_csv_columns(n: int, n_params: int, m: int = 1) -> tuple:
    """The columns of a spatial run's timeseries.csv (issue 12, general form): forces and
    constraint values per constraint (lam1..lamm, phi1..phim), the tool point (x, y, z) and
    its rotation vector (rx, ry, rz, rad, world axes), each with its desired value, then
    p_hat, q_des, tau_applied as for planar runs."""
    return ("t", *_joints("q", n), *_joints("qd", n), *_joints("qd_hat", n), *_joints("tau", n),
            *_joints("lam", m), *_joints("lam_hat", m), *_joints("lam_des", m),
            "x", "y", "z", "x_des", "y_des", "z_des", "rx", "ry", "rz", "rx_des", "ry_des",
            "rz_des", *_joints("phi", m), *_joints("p_hat", n_params), *_joints("q_des", n),
            *_joints("tau_applied", n))


# Units of every CSV column stem (and of the Result arrays of the same name).
UNITS = {"t": "s", "q": "rad", "qd": "rad/s", "qd_hat": "rad/s", "tau": "N m", "lam": "N",
         "lam_hat": "N", "lam_des": "N", "x": "m", "y": "m", "phi_tool": "rad", "x_des": "m",
         "y_des": "m", "phi_tool_des": "rad", "phi_constraint": "m", "phi": "m",
         "p_hat": "SI (per parameter: kg m^2, N m or N m s/rad)", "q_des": "rad",
         "tau_applied": "N m", "saturated": "joints", "streamed": "see loop.STAT_*",
         "fault": "code (supervisor.REASONS)",
         "z": "m", "z_des": "m", "rot": "rad", "rot_des": "rad",
         **{f"r{axis}{des}": "rad" for axis in "xyz" for des in ("", "_des")}}  # CSV's rx..

# The columns for the paper's 3-joint, 15-parameter arm.
CSV_COLUMNS = csv_columns(3, 15)

ARRAYS = ("t", "q", "qd", "qd_hat", "tau", "lam", "lam_hat", "lam_des", "p_hat", "phi",
          "x", "y", "phi_tool", "x_des", "y_des", "phi_tool_des", "q_des", "tau_applied",
          "saturated", "streamed")
SPATIAL_ARRAYS = ("z", "z_des", "rot", "rot_des")  # spatial runs only (None otherwise)
OPTIONAL_ARRAYS = ("phase",)  # runs of a task of phases only (None otherwise)


@dataclass(frozen=True)
class Result:
    """One closed-loop run: every logged signal, the scenario and the provenance.

    Arrays have time as their leading axis: K samples at t_k = k T, n joints, P parameters,
    m constraints (the 1-D arrays of lam and its kin become (K, m) for m > 1). The truth
    (q, qd, lam) is logged for metrics only: no observer or controller read it.

    Attributes
    ----------
    t : ndarray, shape (K,)
        Sample times, s.
    q, qd : ndarray, shape (K, n)
        True joint angles (rad) and velocities (rad/s).
    qd_hat : ndarray, shape (K, n)
        The observer's velocity estimate, rad/s.
    tau : ndarray, shape (K, n)
        The commanded torque, N m.
    lam, lam_hat, lam_des : ndarray, shape (K,) or (K, m)
        True, estimated and desired contact force, N (lam > 0: the tool presses).
    p_hat : ndarray, shape (K, P)
        The controller's parameter estimate (eq. 32).
    phi : ndarray, shape (K,) or (K, m)
        The constraint value phi(q), m (eq. 2; 0 on the surface).
    x, y, phi_tool : ndarray, shape (K,)
        Tool pose: position (m) and, for planar arms, orientation (rad). For spatial runs
        phi_tool is the rotation angle of R_des^T R (the orientation error).
    x_des, y_des, phi_tool_des : ndarray, shape (K,)
        The desired tool pose (phi_tool_des is 0 for spatial runs).
    q_des : ndarray, shape (K, n)
        The desired joint angles, rad.
    tau_applied : ndarray, shape (K, n)
        The torque the drives applied (after saturation and quantisation), N m.
    saturated : ndarray, shape (K,)
        Number of saturated joints per sample.
    streamed : ndarray
        The loop's per-window statistics (the spec windows and the whole run).
    scenario : Scenario
        The resolved scenario of the run.
    provenance : dict
        Command line, versions, platform, git revision (what run.json records).
    complete : bool
        False when the run stopped early (diverged); see `status`.
    status : str
        ``"complete"`` or the time, quantity and value at which the run stopped.
    z, z_des : ndarray, shape (K,), or None
        Spatial runs: the tool point's z and its desired value, m.
    rot, rot_des : ndarray, shape (K, 3), or None
        Spatial runs: the tool frame's rotation vector and its desired value, rad (world axes).
    supervised : bool
        Whether the safety supervisor ran (`[supervisor]` enabled).
    fault : supervisor.Fault or None
        The supervisor's trip (reason, time s, value, joint), None if it did not trip.
    phase : ndarray, shape (K,), or None
        A task of phases (controller phased-hybrid): the phase code of every sample
        (`sensorless.phases.NAMES`: 0 approach, 1 touch, 2 press, 3 slide, 4 leave, 5 done).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qd_hat: np.ndarray
    tau: np.ndarray
    lam: np.ndarray
    lam_hat: np.ndarray
    lam_des: np.ndarray
    p_hat: np.ndarray
    phi: np.ndarray
    x: np.ndarray
    y: np.ndarray
    phi_tool: np.ndarray
    x_des: np.ndarray
    y_des: np.ndarray
    phi_tool_des: np.ndarray
    q_des: np.ndarray
    tau_applied: np.ndarray
    saturated: np.ndarray
    streamed: np.ndarray
    scenario: object
    provenance: dict = field(default_factory=dict)
    complete: bool = True
    status: str = "complete"
    z: np.ndarray | None = None
    z_des: np.ndarray | None = None
    rot: np.ndarray | None = None
    rot_des: np.ndarray | None = None
    supervised: bool = False
    fault: object = None
    phase: np.ndarray | None = None

    @property
    def fault_code(self) -> np.ndarray | None:
        """Per sample: 0 before the supervisor's trip, the reason's code
        (`supervisor.REASONS`) from it on; None for a run without the supervisor."""
        if not self.supervised:
            return None
        from .supervisor import REASONS
        code = np.zeros(len(self.t))
        if self.fault is not None:
            code[self.t >= self.fault.time - 1e-12] = REASONS.index(self.fault.reason)
        return code

    @property
    def spatial(self) -> bool:
        return self.z is not None

    def csv_columns(self) -> tuple:
        """The header of timeseries.csv for this run's number of joints and parameters.

        Returns
        -------
        tuple of str
            ``t, q1..qn, qd1..qn, qd_hat1..qn, tau1..qn, lam, lam_hat, lam_des, ...``, the
            columns of the output-files reference.
        """
        # appended, so that readers keep working: the phase (a task of phases), then the
        # supervisor's fault code
        extra = (("phase",) if self.phase is not None else ()) + (
            ("fault",) if self.supervised else ())
        if self.spatial:
            m = 1 if np.ndim(self.lam) == 1 else np.shape(self.lam)[1]
            return spatial_csv_columns(np.shape(self.q)[1], np.shape(self.p_hat)[1], m) + extra
        return csv_columns(np.shape(self.q)[1], np.shape(self.p_hat)[1]) + extra

    def csv_table(self) -> np.ndarray:
        columns = [self._csv_table()]
        if self.phase is not None:
            columns.append(self.phase)
        if self.supervised:
            columns.append(self.fault_code)
        return columns[0] if len(columns) == 1 else np.column_stack(columns)

    def _csv_table(self) -> np.ndarray:
        if self.spatial:
            return np.column_stack([self.t, self.q, self.qd, self.qd_hat, self.tau, self.lam,
                                    self.lam_hat, self.lam_des, self.x, self.y, self.z,
                                    self.x_des, self.y_des, self.z_des, self.rot, self.rot_des,
                                    self.phi, self.p_hat, self.q_des, self.tau_applied])
        return np.column_stack([self.t, self.q, self.qd, self.qd_hat, self.tau, self.lam,
                                self.lam_hat, self.lam_des, self.x, self.y, self.phi_tool,
                                self.x_des, self.y_des, self.phi_tool_des, self.phi,
                                self.p_hat, self.q_des, self.tau_applied])

    def save(self, directory) -> Path:
        """Write the run into a folder as a unit, as ``sensorless run`` does.

        A reader of the folder finds the earlier complete folder or this one, never a mix
        (``outdir.output_folder``): timeseries.csv, scenario.toml, result.npz, run.json and
        manifest.json (and PARTIAL for a partial run).

        Parameters
        ----------
        directory : str or path-like
            The output folder; replaced only if it is empty or an earlier output folder.

        Returns
        -------
        pathlib.Path
            The folder written.

        Raises
        ------
        ConfigError
            The folder holds other files, or cannot be written.
        """
        with output_folder(directory) as tmp:
            self.write_files(tmp)
        return Path(directory)

    def write_files(self, directory) -> Path:
        """Write timeseries.csv, scenario.toml, result.npz and run.json into the existing
        folder `directory` (no swap: for use inside `output_folder`), and for a partial run
        a file PARTIAL holding its status line. timeseries.csv stays a plain table (a
        header line, then numbers) whether the run is complete or not: run.json and
        PARTIAL say which."""
        directory = Path(directory)
        header = ",".join(self.csv_columns())
        with open_for_writing(directory / "timeseries.csv") as fh:
            np.savetxt(fh, self.csv_table(), delimiter=",", header=header, comments="",
                       fmt="%.17g")
        toml_text = dumps_scenario(self.scenario)
        with open_for_writing(directory / "scenario.toml") as fh:
            fh.write(toml_text.encode())
        with open_for_writing(directory / "result.npz") as fh:
            np.savez(fh, **{name: getattr(self, name) for name in ARRAYS + SPATIAL_ARRAYS
                            + OPTIONAL_ARRAYS if getattr(self, name) is not None})
        if not self.complete:
            with open_for_writing(directory / PARTIAL) as fh:
                fh.write(f"PARTIAL RUN: {self.status}\n".encode())
        # provenance (`sensorless.provenance`): versions, platform, git revision, UTC time,
        # the command line if the CLI added it, and the SHA-256 of the scenario.toml above
        provenance = {**self.provenance, "scenario_sha256": scenario_sha256(toml_text)}
        meta = {"complete": self.complete, "status": self.status, "provenance": provenance}
        if self.supervised:  # the supervisor's trip, or null
            meta["fault"] = None if self.fault is None else dict(self.fault._asdict())
        with open_for_writing(directory / "run.json") as fh:
            fh.write(json.dumps(meta, indent=2).encode())
        return directory

    @classmethod
    def load(cls, directory) -> "Result":
        """Read back what `save` wrote, arrays bit for bit.

        Parameters
        ----------
        directory : str or path-like
            A folder written by `save` or ``sensorless run``.

        Returns
        -------
        Result
            The run, with its scenario and provenance.

        Raises
        ------
        ConfigError
            The folder is incomplete or does not match its manifest (it was modified).
        """
        directory = Path(directory)
        verify(directory)
        data = load_arrays(directory / "result.npz")
        try:
            meta = json.loads((directory / "run.json").read_text(encoding="utf-8"))
            provenance, complete, status = meta["provenance"], meta["complete"], meta["status"]
            if not (isinstance(provenance, dict) and isinstance(complete, bool)
                    and isinstance(status, str)):
                raise TypeError
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ConfigError("results", str(directory / "run.json"),
                              f"not a run.json of sensorless ({exc.__class__.__name__})") from None
        extra = {}
        if "fault" in meta:
            from .supervisor import Fault
            fault = meta["fault"]
            extra = {"supervised": True,
                     "fault": None if fault is None else Fault(**fault)}
        return cls(**data, scenario=load_scenario_file(directory / "scenario.toml"),
                   provenance=provenance, complete=complete, status=status, **extra)


def load_arrays(path) -> dict:
    """The arrays of a result.npz, checked to be what `Result.write_files` writes: exactly
    its names (the spatial four together or not at all), numbers only (no pickled
    objects), time-major shapes that agree with each other, finite increasing times and
    finite first samples. A file that matches its manifest but was made or edited by hand
    (wrong shapes, types or names, NaN only, truncated) is refused with a ConfigError
    naming the first problem, before a reader indexes into it."""
    import zipfile

    def refuse(why):
        raise ConfigError("results", str(path), f"not a result.npz of sensorless: {why}")

    try:
        with np.load(path, allow_pickle=False) as arrays:
            names = set(arrays.files)
            missing = [n for n in ARRAYS if n not in names]
            unknown = sorted(names - set(ARRAYS) - set(SPATIAL_ARRAYS) - set(OPTIONAL_ARRAYS))
            if missing or unknown:
                refuse(f"missing {missing[0]!r}" if missing else f"unknown array {unknown[0]!r}")
            spatial = [n for n in SPATIAL_ARRAYS if n in names]
            if spatial and len(spatial) != len(SPATIAL_ARRAYS):
                refuse("a spatial run needs all of " + ", ".join(SPATIAL_ARRAYS))
            data = {name: arrays[name] for name in (*ARRAYS, *spatial,
                                                    *(n for n in OPTIONAL_ARRAYS if n in names))}
    except ConfigError:
        raise
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        refuse(f"cannot be read ({exc.__class__.__name__})")
    for name, value in data.items():
        kind = "iub" if name in ("saturated", "phase") else "f"
        if value.dtype.kind not in kind:
            refuse(f"{name} has dtype {value.dtype}, expected "
                   + ("integers" if name == "saturated" else "floating-point numbers"))
    t = data["t"]
    if t.ndim != 1 or len(t) < 1:
        refuse(f"t has shape {t.shape}, expected (samples,) with at least one sample")
    samples = len(t)
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        refuse("t is not a finite, increasing time axis")
    n = data["q"].shape[1] if data["q"].ndim == 2 else -1
    lam = data["lam"]
    m_tail = lam.shape[1:]
    from .metrics import SPEC_WINDOWS
    from .loop import N_STATS

    expected = {"q": (samples, n), "qd": (samples, n), "qd_hat": (samples, n),
                "tau": (samples, n), "q_des": (samples, n), "tau_applied": (samples, n),
                "lam": (samples, *m_tail), "lam_hat": (samples, *m_tail),
                "lam_des": (samples, *m_tail), "phi": (samples, *m_tail),
                "p_hat": (samples, data["p_hat"].shape[-1] if data["p_hat"].ndim == 2 else -1),
                "saturated": (samples,), "phase": (samples,), "streamed": (len(SPEC_WINDOWS) + 1, N_STATS),
                **{name: (samples,) for name in ("x", "y", "phi_tool", "x_des", "y_des",
                                                  "phi_tool_des", "z", "z_des")},
                "rot": (samples, 3), "rot_des": (samples, 3)}
    if n < 1:
        refuse(f"q has shape {data['q'].shape}, expected (samples, joints)")
    if len(m_tail) > 1 or (m_tail and m_tail[0] < 1):
        refuse(f"lam has shape {lam.shape}, expected (samples,) or (samples, constraints)")
    for name, value in data.items():
        if name != "t" and value.shape != expected[name]:
            shape = "(" + ", ".join(str(d) for d in expected[name]) + ")"
            refuse(f"{name} has shape {value.shape}, expected {shape} for {samples} samples")
    if data["p_hat"].shape[1] < 1:
        refuse("p_hat has no parameters")
    for name in ("q", "x", "y"):
        if not np.all(np.isfinite(data[name][0])):
            refuse(f"{name} has no finite first sample")
    return data

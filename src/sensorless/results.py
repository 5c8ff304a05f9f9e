"""The one Result type: time-major arrays, the resolved scenario, provenance, status."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .configio import dumps_scenario, load_scenario_file



def csv_columns(n: int) -> tuple:
    """The exact columns of timeseries.csv for an n-joint arm (SI units, radians), in order."""
    per_joint = [f"{name}{j + 1}" for name in ("q", "qd", "qd_hat", "tau") for j in range(n)]
    return ("t", *per_joint, "lam", "lam_hat", "lam_des", "x", "y", "phi_tool", "x_des",
            "y_des", "phi_tool_des", "phi_constraint")


CSV_COLUMNS = csv_columns(3)  # the A465's

ARRAYS = ("t", "q", "qd", "qd_hat", "tau", "lam", "lam_hat", "lam_des", "p_hat", "phi",
          "x", "y", "phi_tool", "x_des", "y_des", "phi_tool_des", "q_des", "tau_applied",
          "saturated", "streamed")


@dataclass(frozen=True)
class Result:
    """One closed-loop run. Arrays have time as their leading axis (samples at t_k = k T).

    q, qd: true joint angles/velocities (rad, rad/s; truth, for metrics only); qd_hat: the
    observer's velocity estimate; tau: commanded torque (N m), tau_applied: what the drives
    applied (saturation, quantisation), saturated: saturated joints per sample;
    lam, lam_hat, lam_des: true,
    estimated and desired contact force (N); p_hat: the controller's parameter estimate;
    phi: the constraint value phi(q) (m); x, y, phi_tool and their _des: tool pose (m, rad).
    `streamed`: the loop's per-window statistics (loop.STAT_*; windows metrics.SPEC_WINDOWS
    and the whole run). `complete` is False when the run stopped early (see `status`).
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

    def csv_table(self) -> np.ndarray:
        return np.column_stack([self.t, self.q, self.qd, self.qd_hat, self.tau, self.lam,
                                self.lam_hat, self.lam_des, self.x, self.y, self.phi_tool,
                                self.x_des, self.y_des, self.phi_tool_des, self.phi])

    def save(self, directory) -> Path:
        """Write timeseries.csv, scenario.toml, result.npz and run.json into `directory`.

        Each file is written to a temporary name and renamed, so an interrupted run never
        leaves a file that looks complete; a partial run says so in its CSV header and
        in run.json.
        """
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        header = ",".join(csv_columns(self.q.shape[1]))
        comments = "" if self.complete else f"# PARTIAL RUN: {self.status}\n"
        with atomic_write(directory / "timeseries.csv") as fh:
            fh.write(comments.encode())
            np.savetxt(fh, self.csv_table(), delimiter=",", header=header, comments="",
                       fmt="%.17g")
        with atomic_write(directory / "scenario.toml") as fh:
            fh.write(dumps_scenario(self.scenario).encode())
        with atomic_write(directory / "result.npz") as fh:
            np.savez(fh, **{name: getattr(self, name) for name in ARRAYS})
        meta = {"complete": self.complete, "status": self.status, "provenance": self.provenance}
        with atomic_write(directory / "run.json") as fh:
            fh.write(json.dumps(meta, indent=2).encode())
        return directory

    @classmethod
    def load(cls, directory) -> "Result":
        """Read back what `save` wrote (arrays bit for bit)."""
        directory = Path(directory)
        arrays = np.load(directory / "result.npz")
        meta = json.loads((directory / "run.json").read_text())
        return cls(**{name: arrays[name] for name in ARRAYS},
                   scenario=load_scenario_file(directory / "scenario.toml"),
                   provenance=meta["provenance"], complete=meta["complete"],
                   status=meta["status"])

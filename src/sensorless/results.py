"""The one Result type: time-major arrays, the resolved scenario, provenance, status."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .configio import dumps_scenario, load_scenario_file
from .outdir import open_for_writing, output_folder, verify

PARTIAL = "PARTIAL"  # marker file of a partial run (its status line)

# The exact columns of timeseries.csv (SI units, radians), in order.
CSV_COLUMNS = ("t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qd_hat1", "qd_hat2", "qd_hat3",
               "tau1", "tau2", "tau3", "lam", "lam_hat", "lam_des", "x", "y", "phi_tool",
               "x_des", "y_des", "phi_tool_des", "phi_constraint")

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
        """Write the run into `directory` as a unit (see `outdir.output_folder`): a reader
        of `directory` finds the earlier complete folder or this one, never a mix."""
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
        header = ",".join(CSV_COLUMNS)
        with open_for_writing(directory / "timeseries.csv") as fh:
            np.savetxt(fh, self.csv_table(), delimiter=",", header=header, comments="",
                       fmt="%.17g")
        with open_for_writing(directory / "scenario.toml") as fh:
            fh.write(dumps_scenario(self.scenario).encode())
        with open_for_writing(directory / "result.npz") as fh:
            np.savez(fh, **{name: getattr(self, name) for name in ARRAYS})
        if not self.complete:
            with open_for_writing(directory / PARTIAL) as fh:
                fh.write(f"PARTIAL RUN: {self.status}\n".encode())
        meta = {"complete": self.complete, "status": self.status, "provenance": self.provenance}
        with open_for_writing(directory / "run.json") as fh:
            fh.write(json.dumps(meta, indent=2).encode())
        return directory

    @classmethod
    def load(cls, directory) -> "Result":
        """Read back what `save` wrote (arrays bit for bit), after checking the folder
        against its manifest: a folder that is incomplete or was modified is refused
        (ConfigError)."""
        directory = Path(directory)
        verify(directory)
        with np.load(directory / "result.npz") as arrays:
            data = {name: arrays[name] for name in ARRAYS}
        meta = json.loads((directory / "run.json").read_text())
        return cls(**data, scenario=load_scenario_file(directory / "scenario.toml"),
                   provenance=meta["provenance"], complete=meta["complete"],
                   status=meta["status"])

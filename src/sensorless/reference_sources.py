"""Reference sources: where the loop's references at control instant t_k come from.

The closed loop (`loop.closed_loop`) and the per-step API (`realtime`) read, at every
instant k, the desired joint angles, velocities and accelerations, the desired force and
the desired tool pose,

    row = (q_des, qd_des, qdd_des, lam_des, x_des)   (n,), (n,), (n,), float, (pose_size,)

from a *reference source*: a kind's bundle (a namedtuple of arrays) with three generic
kernels, resolved at compile time on the bundle's type (`kinds.generic`) like every
other kind, so that the loop never branches on a kind code:

    status = reference_update(source, robot, surface, k, T, y)   # before the row is read
    row = reference_row(source, k)                                # borrowed views
    reference_steps(source)                                       # instants it has

Registered kinds (`SOURCES`):

- ``"precomputed"``: `Precomputed`, the arrays a scenario's path was computed into
  before the run (`trajectories.build_references`, `tasks_spatial.task_references`);
  its update does nothing and its row is row k of the arrays (the values are read
  exactly as before this hook existed, so runs are bit for bit those of before).
- ``"online"``: `online.Online` (module `reference_online`), targets streamed while the
  loop runs (`RealtimeController.set_target`): a pose and a force target, each reached
  along a quintic in time, turned into joint references by the posture-optimal inverse
  kinematics one period ahead, warm-started from the last solution. O(1) memory, no
  end time.

How another kind plugs in (e.g. task phases: approach, touch, press, leave):

1. a bundle namedtuple of float64 / int64 arrays in its own module, holding its
   parameters, its state and the row it hands out (kernels allocate nothing: they are
   compiled without reference counting, `kinds.NO_NRT`);
2. ``@implement(reference_update, Bundle)``: advance the source to instant k (it is
   called once per instant, k = 0, 1, ... in order, before the controller; y are the
   joint angles sampled at t_k, the only measurement a kind may use). It may be called
   again for an instant already seen (a refused `step` retried): make it idempotent
   (remember the last instant done). Return 0, or a nonzero status the caller reports
   (`REFERENCE_FAILED` for an unreachable target);
3. ``@implement(reference_row, Bundle)``: return ``borrowed((q_des, qd_des, qdd_des,
   lam_des, x_des))`` of its own arrays for instant k (valid until the next update);
4. ``@implement(reference_steps, Bundle)``: the number of instants it can give
   (`UNBOUNDED` for no end);
5. ``SOURCES["name"] = builder`` (a Python function returning the bundle).

The loop's per-step path stays free of Python: the three kernels are compiled into it.
`simulate` passes the precomputed source (`simulate._assembled`); to run another kind in
the closed loop, replace the arguments' references by its bundle
(``args._replace(references=bundle)``, `loop.LoopArguments`); the loop is compiled once per
bundle type. `Result.q_des`, `lam_des` and the desired pose are packed from the
precomputed path (`simulate._pack`), so a kind whose rows differ from it logs its own.
`RealtimeController` takes the source as the third array group of its record.
"""

from __future__ import annotations

from collections import namedtuple

from .borrow import borrowed
from .kinds import generic, generic_on, implement, inline_into_callers

REFERENCE_OK = 0
REFERENCE_FAILED = 1  # the kind could not produce the row (e.g. the IK did not converge)
UNBOUNDED = 2 ** 62  # reference_steps of a source without an end time

SOURCES: dict = {}  # name -> builder of the kind's bundle (see the module docstring)


@generic
def reference_update(source, robot, surface, k, T, y):
    """Advance `source` to control instant k (period T, s; y the sample at t_k, rad);
    returns REFERENCE_OK or a nonzero status."""


@generic_on(0, nrt=True)  # returns borrowed views of the source's own arrays
def reference_row(source, k):
    """(q_des, qd_des, qdd_des, lam_des, x_des) at instant k, borrowed views."""


@generic
def reference_steps(source):
    """How many control instants `source` gives (UNBOUNDED: no end)."""


# The references computed before the run: exactly the arrays of `loop.References`.
Precomputed = namedtuple("Precomputed", "q_des qd_des qdd_des lam_des x_des")


@implement(reference_update, Precomputed)
def _precomputed_update(source, robot, surface, k, T, y):
    inline_into_callers()  # nothing to do: LLVM removes the call
    return REFERENCE_OK


@implement(reference_row, Precomputed)
def _precomputed_row(source, k):
    inline_into_callers()  # the loop reads the arrays itself, as before the hook
    return borrowed((source.q_des[k], source.qd_des[k], source.qdd_des[k],
                     source.lam_des[k], source.x_des[k]))


@implement(reference_steps, Precomputed)
def _precomputed_steps(source):
    inline_into_callers()
    return source.q_des.shape[0]


def precomputed(references) -> Precomputed:
    """The "precomputed" source of a path's references (`trajectories.References` or
    any object with q_des, qd_des, qdd_des, lam_des, x_des arrays of one row per instant)."""
    return Precomputed(references.q_des, references.qd_des, references.qdd_des,
                       references.lam_des, references.x_des)


SOURCES["precomputed"] = precomputed

__all__ = ["Precomputed", "REFERENCE_FAILED", "REFERENCE_OK", "SOURCES", "UNBOUNDED",
           "precomputed", "reference_row", "reference_steps", "reference_update"]

"""Compile the closed loops the test suite runs into numba's on-disk cache, before the tests.

    python tests/warm.py                 # every group, one after the other
    python tests/warm.py GROUP [GROUP…]  # these groups (what tests/conftest.py runs in parallel)

What is compiled is derived from what the package ships, so that a new scenario file or a
new compare row is warmed without a list to keep: the loop of every scenario of
`sensorless.scenarios.names()` (MuJoCo's excepted: it runs outside the loop) and of every
row of compare's default matrix on the claims table's scenario under both default sensing
conditions (what tests/test_claims.py, test_compare*.py and the CLI tests run). A group is
one robot: its loops share the robot's kernels, which one process then compiles once.
Each distinct loop signature is compiled once (`closed_loop.compile`, without running it);
one that is already in the cache is loaded. Prints one line per signature: seconds, source.
"""

from __future__ import annotations

import sys
import time


def _robot_key(scenario) -> str:
    robot = scenario.robot
    return robot if isinstance(robot, str) else f"{type(robot).__name__}:{getattr(robot, 'name', '')}"


def items() -> dict[str, list[tuple]]:
    """{group (a robot): [(what, ...), ...]} of every loop to warm."""
    from sensorless import claims, compare, scenarios

    groups: dict[str, list[tuple]] = {}
    for name in scenarios.names():
        scenario = scenarios.load(name)
        if scenario.plant.engine != "mujoco":
            groups.setdefault(_robot_key(scenario), []).append(("scenario", name))
    base = scenarios.load(claims.TABLE_SCENARIO)
    for c in compare.plan(compare.matrix(), compare.DEFAULT_SENSING, (compare.DEFAULT_RECOVERY,)):
        groups.setdefault(_robot_key(base), []).append(
            ("compare", base.name, c.estimator, c.controller, c.sensing, c.recovery))
    return groups


def _scenario(item):
    from sensorless import compare, scenarios

    if item[0] == "scenario":
        return scenarios.load(item[1])
    _, base, estimator, controller, sensing, recovery = item
    return compare.scenario_for(scenarios.load(base),
                                compare.Combination(estimator, controller, sensing, recovery))


def warm(group_names) -> None:
    import numba

    from sensorless.errors import ConfigError
    from sensorless.loop import closed_loop
    from sensorless.simulate import _run_arguments

    groups = items()
    seen = set()
    for group in group_names:
        for item in groups[group]:
            try:
                _, args = _run_arguments(_scenario(item))
            except ConfigError:  # a row compare refuses: nothing to compile
                continue
            signature = (numba.typeof(args),)
            if signature in seen:
                continue
            seen.add(signature)
            start = time.perf_counter()
            closed_loop.compile(signature)
            print(f"{time.perf_counter() - start:7.1f} s  {group}: {' '.join(map(str, item))}",
                  flush=True)


if __name__ == "__main__":
    names = sys.argv[1:] or list(items())
    warm(names)

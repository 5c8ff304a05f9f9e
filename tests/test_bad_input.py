"""Bad input (issue 6): every mistake gets one clear line, exit status 2, nothing written.

One test per case of the issue: the CLI's stderr is a single line "sensorless: error:
FIELD: got VALUE; ALLOWED" naming the dotted field, with no traceback, and the library
raises ConfigError with the same message. Then divergence (exit 3, partial results saved
and marked) and atomic output (an interrupted write leaves no file that looks complete).

The plant step is control_period / plant.substeps by construction, so a control period
that is not a whole multiple of the plant step cannot be written down; the nearest
mistakes, a non-integer or zero number of substeps, are tested instead.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sensorless import ConfigError, scenarios
from sensorless.cli import main
from sensorless.results import Result
from sensorless.robots import crs_a465 as crs
from sensorless.simulate import prepare

# --- helpers -------------------------------------------------------------------------------


def write(tmp_path, name, text, mode="w"):
    path = tmp_path / name
    if mode == "wb":
        path.write_bytes(text)
    else:
        path.write_text(text, encoding="utf-8")
    return str(path)


def library_message(scenario, overrides=()):
    """The ConfigError message the library gives for the same input (load + prepare)."""
    with pytest.raises(ConfigError) as info:
        prepare(scenarios.load(scenario, list(overrides)))
    return str(info.value)


def check_usage_error(capsys, tmp_path, scenario, overrides=(), *, field, says=(), out=None):
    """Run `sensorless run`; assert exit 2, one line naming `field`, and nothing written."""
    out = Path(out) if out else tmp_path / "out"
    argv = ["run", scenario, "--out", str(out)]
    for item in overrides:
        argv += ["--set", item]
    code = main(argv)
    captured = capsys.readouterr()
    err = captured.err
    assert code == 2, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    assert "Traceback" not in err and captured.out == ""
    prefix = f"sensorless: error: {field}: got "
    assert err.startswith(prefix), err
    for fragment in says:
        assert fragment in err, f"{fragment!r} not in {err!r}"
    if out.is_dir():  # the folder may have been probed for writing, but holds nothing
        assert not any(out.iterdir())
    return err[len("sensorless: error: "):].rstrip("\n")


def check_same_in_library(message, scenario, overrides=()):
    assert library_message(scenario, overrides) == message


# --- files and names -----------------------------------------------------------------------


def test_unknown_scenario_name_suggests_the_closest(capsys, tmp_path):
    msg = check_usage_error(capsys, tmp_path, "paper-fig23", field="scenario",
                            says=("'paper-fig23'", "unknown scenario name", "did you mean 'paper-fig2-3'?"))
    check_same_in_library(msg, "paper-fig23")


def test_missing_file(capsys, tmp_path):
    path = str(tmp_path / "nowhere.toml")
    msg = check_usage_error(capsys, tmp_path, path, field="scenario", says=("no such file", "nowhere.toml"))
    check_same_in_library(msg, path)


def test_unreadable_file_a_directory(capsys, tmp_path):
    (tmp_path / "folder.toml").mkdir()  # tests run as root: chmod 000 would not stop a read
    path = str(tmp_path / "folder.toml")
    msg = check_usage_error(capsys, tmp_path, path, field="scenario", says=("cannot be read", "directory"))
    check_same_in_library(msg, path)


def test_unreadable_file_not_utf8(capsys, tmp_path):
    path = write(tmp_path, "latin1.toml", b'name = "caf\xe9"\n', mode="wb")
    msg = check_usage_error(capsys, tmp_path, path, field="scenario", says=("cannot be read", "UTF-8"))
    check_same_in_library(msg, path)


def test_malformed_toml_gives_the_line(capsys, tmp_path):
    path = write(tmp_path, "broken.toml", 'name = "x"\n\n[observer\norder = 2\n')
    msg = check_usage_error(capsys, tmp_path, path, field="scenario",
                            says=("malformed TOML", "line 3"))
    check_same_in_library(msg, path)


def test_malformed_yaml_gives_the_line(capsys, tmp_path):
    pytest.importorskip("yaml")
    path = write(tmp_path, "broken.yaml", "name: x\nobserver:\n  order: 2\n   model: [true\n")
    msg = check_usage_error(capsys, tmp_path, path, field="scenario",
                            says=("malformed YAML", "line 4"))
    check_same_in_library(msg, path)


def test_yaml_scenario_is_validated_like_toml(capsys, tmp_path):
    pytest.importorskip("yaml")
    path = write(tmp_path, "typo.yaml", "observer:\n  ordr: 2\n")
    check_usage_error(capsys, tmp_path, path, field="observer.ordr",
                      says=("did you mean 'observer.order'?",))


# --- keys, types, numbers ------------------------------------------------------------------


def test_unknown_key_in_a_file_suggests_the_closest(capsys, tmp_path):
    path = write(tmp_path, "typo.toml", "[observer]\nordr = 2\n")
    msg = check_usage_error(capsys, tmp_path, path, field="observer.ordr",
                            says=("unknown key", "did you mean 'observer.order'?"))
    check_same_in_library(msg, path)


def test_unknown_key_in_an_override_suggests_the_closest(capsys, tmp_path):
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", ["plant.contact.stifness=1e5"],
                            field="plant.contact.stifness",
                            says=("did you mean 'plant.contact.stiffness'?",))
    check_same_in_library(msg, "paper-fig2-3", ["plant.contact.stifness=1e5"])
    check_usage_error(capsys, tmp_path, "paper-fig2-3", ["controler.eta=0.1"], field="controler",
                      says=("did you mean 'controller'?",))


def test_malformed_override(capsys, tmp_path):
    check_usage_error(capsys, tmp_path, "paper-fig2-3", ["controller.eta"], field="--set",
                      says=("KEY=VALUE",))
    check_usage_error(capsys, tmp_path, "paper-fig2-3", ["duration.x=1"], field="duration",
                      says=("is a value, not a section",))


@pytest.mark.parametrize("text, field, says", [
    ('[observer]\norder = "two"\n', "observer.order", "expected an integer"),
    ("[observer]\norder = 2.0\n", "observer.order", "expected an integer"),
    ("duration = { seconds = 3 }\n", "duration", "expected a number"),
    ("duration = true\n", "duration", "expected a number"),
    ('[controller]\nK_d = "twenty"\n', "controller.K_d", "expected one number or a list"),
    ('[controller]\nK_d = [20, "10", 2]\n', "controller.K_d", "list of finite numbers"),
    ("plant = 3\n", "plant", "expected a table"),
    ("[sensing]\nseed = 1.5\n", "sensing.seed", "expected an integer"),
], ids=["str-for-int", "float-for-int", "table-for-number", "bool-for-number", "str-for-gain",
        "str-in-list", "number-for-section", "float-for-seed"])
def test_wrong_type(capsys, tmp_path, text, field, says):
    path = write(tmp_path, "types.toml", text)
    msg = check_usage_error(capsys, tmp_path, path, field=field, says=(says,))
    check_same_in_library(msg, path)


@pytest.mark.parametrize("text, field", [
    ("control_period = nan\n", "control_period"),
    ("duration = inf\n", "duration"),
    ("[controller]\nK_d = [20.0, -inf, 2.0]\n", "controller.K_d"),
    ("[plant.contact]\nstiffness = nan\n", "plant.contact.stiffness"),
    ("duration = 1" + "0" * 400 + "\n", "duration"),  # an integer beyond float range
], ids=["nan", "inf", "-inf-in-list", "nested-nan", "huge-int"])
def test_non_finite_number(capsys, tmp_path, text, field):
    path = write(tmp_path, "nonfinite.toml", text)
    msg = check_usage_error(capsys, tmp_path, path, field=field, says=("finite",))
    check_same_in_library(msg, path)


# --- out-of-range values -------------------------------------------------------------------


OUT_OF_RANGE = [
    ("control_period=0", "control_period", "positive"),
    ("control_period=-0.001", "control_period", "positive"),
    ("duration=0", "duration", "positive"),
    ("duration=10.0005", "duration", "whole number of control periods"),
    ("controller.K_d=[20,0,2]", "controller.K_d", "positive-definite"),
    ("controller.K_d=[20,-10,2]", "controller.K_d", "positive-definite"),
    ("controller.L=[20,20,-1]", "controller.L", "positive"),
    ("controller.Gamma_inv=[-1,0.5,0.5,0.5,0.5,0.5,0.5,0.5,5,5,5,5,1,1,1]", "controller.Gamma_inv", "non-negative"),
    ("controller.mu=-1", "controller.mu", ">= 0"),
    ("observer.order=0", "observer.order", "from 1 to 4"),
    ("observer.order=5", "observer.order", "from 1 to 4"),
    ("observer.omega0=0", "observer.omega0", "positive"),
    ("observer.poles=[-50,-50,50,-50]", "observer.poles", "Hurwitz"),
    ("observer.gains=[1,2,3]", "observer.gains", "expected 4 numbers"),
    ("plant.substeps=0", "plant.substeps", "whole multiple of the plant step"),
    ("plant.substeps=2.5", "plant.substeps", "expected an integer"),
    ("plant.baumgarte=0", "plant.baumgarte", "positive"),
    ("plant.contact.stiffness=-1", "plant.contact.stiffness", "positive"),
    ("model_error.relative=1.5", "model_error.relative", "below 1"),
    ("sensing.delay_periods=-1", "sensing.delay_periods", "from 0 to 1000"),
    ("actuation.torque_limit=[-5,0,0]", "actuation.torque_limit", ">= 0"),
    ("plant.joint_coulomb=[0.5,-1,0]", "plant.joint_coulomb", "finite numbers >= 0"),
    ("name=../../etc", "name", "letters, digits and"),  # the default output folder is out/NAME
]


@pytest.mark.parametrize("override, field, says", OUT_OF_RANGE, ids=[c[0] for c in OUT_OF_RANGE])
def test_out_of_range(capsys, tmp_path, override, field, says):
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", [override], field=field, says=(says,))
    check_same_in_library(msg, "paper-fig2-3", [override])


def test_too_few_plant_substeps_for_a_stiff_contact(capsys, tmp_path):
    overrides = ["plant.contact.model=compliant", "plant.contact.stiffness=1e7"]
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", overrides, field="plant.substeps",
                            says=("got 1;", "compliant contact", "use plant.substeps >="))
    check_same_in_library(msg, "paper-fig2-3", overrides)
    need = int(msg.split("use plant.substeps >= ")[1].split()[0])
    prepare(scenarios.load("paper-fig2-3", overrides + [f"plant.substeps={need}"]))  # enough


def test_poles_too_fast_for_the_discretised_observer(capsys, tmp_path):
    # omega0 T = 2: the forward-Euler poles 1 - omega0 T reach the unit circle
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", ["observer.omega0=2000"],
                            field="observer.omega0", says=("too fast for the control period 0.001 s",))
    check_same_in_library(msg, "paper-fig2-3", ["observer.omega0=2000"])
    check_usage_error(capsys, tmp_path, "paper-fig2-3", ["observer.poles=[-3000,-3000,-3000,-3000]"],
                      field="observer.poles", says=("too fast for the control period",))
    check_usage_error(capsys, tmp_path, "paper-fig2-3", ["observer.omega0=1e300"],
                      field="observer.omega0", says=("too fast for the control period",))
    # Hurwitz but lightly damped, -100 +/- 1400j (twice): |1 + T p| = 1.66, unstable at 1 ms
    # although |p| T < 2; only explicit gains can say this (poles are real in a scenario)
    poles = [-100 + 1400j, -100 - 1400j] * 2
    gains = np.real(np.poly(poles))[1:][::-1].tolist()  # lam_0 .. lam_3
    override = "observer.gains=[" + ",".join(repr(g) for g in gains) + "]"
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", [override], field="observer.gains",
                            says=("too fast for the control period", "spectral radius"))
    check_same_in_library(msg, "paper-fig2-3", [override])


# --- the path ------------------------------------------------------------------------------


def test_trajectory_leaving_the_workspace(capsys, tmp_path):
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", ["trajectory.length=1.0"],
                            field="trajectory", says=("t=2.339 s", "x=0.6084 m", "y=0.6396 m", "reach"))
    check_same_in_library(msg, "paper-fig2-3", ["trajectory.length=1.0"])


def test_trajectory_leaving_the_joint_limits(capsys, tmp_path):
    # down the surface to below the base plate: J3 leaves its limits part-way, at t = 3.9 s
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", ["trajectory.length=-0.3"],
                            field="trajectory", says=("t=3.919 s", "x=0.3393 m", "y=-0.0266 m",
                                                      "joint limits"))
    check_same_in_library(msg, "paper-fig2-3", ["trajectory.length=-0.3"])


def test_path_through_a_singular_configuration(capsys, tmp_path):
    """End the move 0.1 um short of where the wrist leaves the reach circle: the arm ends
    stretched (q2 -> 0, det J = l1 l2 sin q2 -> 0) while still reachable and in its limits."""
    omega, phi = math.radians(68.0), math.radians(-22.0)
    tangent = np.array([math.cos(omega), math.sin(omega)])
    # wrist(s) - shoulder = c + s t; |c + s t| = l1 + l2 at the exit arc length
    c = np.array([0.35, 0.0]) - crs.L3 * np.array([math.cos(phi), math.sin(phi)]) - [0.0, crs.D1]
    b, cc = 2 * c @ tangent, c @ c - (crs.L1 + crs.L2) ** 2
    s_exit = float(-b + math.sqrt(b * b - 4 * cc)) / 2
    override = f"trajectory.length={s_exit - 0.25 - 1e-7!r}"
    msg = check_usage_error(capsys, tmp_path, "paper-fig2-3", [override], field="trajectory",
                            says=("singular", "t=4.9", "q=[", "|det J|"))
    check_same_in_library(msg, "paper-fig2-3", [override])


# --- output --------------------------------------------------------------------------------


def test_unwritable_output_directory(capsys, tmp_path):
    (tmp_path / "a-file").write_text("not a folder")
    out = tmp_path / "a-file" / "run"
    check_usage_error(capsys, tmp_path, "paper-fig2-3", field="--out", out=out,
                      says=("cannot be written", "a-file"))
    assert (tmp_path / "a-file").read_text() == "not a folder"


def test_argument_errors_are_one_line_too(capsys):
    with pytest.raises(SystemExit) as info:
        main(["run"])  # no scenario
    err = capsys.readouterr().err
    assert info.value.code == 2 and err.count("\n") == 1 and "scenario" in err


def test_the_installed_command_exits_2_without_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sensorless", "run", "paper-fig23",
                           "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert "did you mean 'paper-fig2-3'?" in proc.stderr


# --- divergence ----------------------------------------------------------------------------


@pytest.mark.parametrize("overrides, says", [
    (["plant.max_force=30"], ("lam = 30.", "plant.max_force")),
    (["plant.max_joint_speed=0.1"], ("rad/s", "plant.max_joint_speed")),
    # a real blow-up: 3000 N s/m of viscous surface friction is beyond the controller
    (["plant.contact.viscous_friction=3000", "duration=3.0"], ("qd3 = ", "plant.max_joint_speed")),
], ids=["force-bound", "speed-bound", "viscous-friction-blow-up"])
def test_divergence_exits_3_with_partial_marked_results(capsys, tmp_path, overrides, says):
    out = tmp_path / "out"
    # --no-check: the stability check refuses the blow-up before it runs (exit 3, nothing
    # written; tests/test_stability.py); here the run's own divergence report is tested
    argv = ["run", "paper-fig2-3", "--out", str(out), "--no-check"]
    for item in overrides:
        argv += ["--set", item]
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 3 and "Traceback" not in err
    line = err.splitlines()[0]
    assert line.startswith("sensorless: run diverged: diverged at t = ")
    time = float(line.split("t = ")[1].split()[0])
    for fragment in says:
        assert fragment in line
    assert "PARTIAL RUN" in err.splitlines()[1] and str(out) in err.splitlines()[1]
    # timeseries.csv stays a plain table: one header line, then numbers (issue 10 item 8)
    lines = (out / "timeseries.csv").read_text().splitlines()
    assert lines[0].startswith("t,q1,") and not any(line.startswith("#") for line in lines)
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert data[-1, 0] == pytest.approx(time) and data[-1, 0] < 10.0
    named = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    assert named.dtype.names == tuple(lines[0].split(",")) and len(named) == len(data)
    assert named["t"][-1] == pytest.approx(time)
    import pandas
    frame = pandas.read_csv(out / "timeseries.csv")
    assert list(frame.columns) == lines[0].split(",") and frame.shape == data.shape
    assert frame["t"].iloc[-1] == pytest.approx(time)
    # partial is said in run.json, in a marker file and on the console
    meta = json.loads((out / "run.json").read_text())
    assert meta["complete"] is False and meta["status"].startswith("diverged at t = ")
    assert (out / "PARTIAL").read_text().startswith("PARTIAL RUN: diverged at t = ")
    result = Result.load(out)
    assert not result.complete and result.t[-1] == pytest.approx(time)


# --- atomic output -------------------------------------------------------------------------


@pytest.mark.parametrize("interrupt, code", [
    (lambda fh: OSError(28, "No space left on device", fh.name), 4),  # as the OS raises it
    (lambda fh: KeyboardInterrupt(), 130)], ids=["error", "ctrl-c"])
def test_interrupted_write_leaves_the_earlier_run_whole(monkeypatch, capsys, tmp_path, interrupt, code):
    out = tmp_path / "out"
    assert main(["run", "paper-fig2-3", "--out", str(out), "--set", "duration=0.2"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()

    def savetxt_then_fail(fh, table, **kwargs):
        fh.write(b"t,q1,q2\n0,1,2\n")  # half a table, then the interruption
        raise interrupt(fh)

    monkeypatch.setattr(np, "savetxt", savetxt_then_fail)
    assert main(["run", "paper-fig2-3", "--out", str(out), "--set", "duration=0.3"]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    if code == 4:  # names the final path (not the temporary folder) and the OS's reason
        assert err == f"sensorless: error: {out}/timeseries.csv: cannot be written: No space left on device\n"
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # no temporary folder left
    monkeypatch.undo()
    assert Result.load(out).t[-1] == pytest.approx(0.2)


# --- small cases of the hardening pass -------------------------------------------------------


def test_an_empty_scenario_name_is_named_as_empty(capsys, tmp_path):
    """`sensorless run ""` reports the empty string (Path("") is "." and was reported as
    the current folder, `got '.'`)."""
    msg = check_usage_error(capsys, tmp_path, "", field="scenario",
                            says=("got ''", "an empty name", "paper-fig2-3"))
    check_same_in_library(msg, "")
    msg = check_usage_error(capsys, tmp_path, "  ", field="scenario", says=("an empty name",))


def test_a_path_out_of_the_joint_limits_suggests_the_ik_start(capsys, tmp_path):
    """The Panda's circle moved to x = 0.1 m needs q4 beyond its limit from the default
    IK start: one line naming the sample, the joints, the whole pose and the setting
    (task.q_start_deg) that changes the posture."""
    pytest.importorskip("pinocchio")
    overrides = ("task.centre=[0.1, 0.0, 0.2]", "duration=0.5")
    msg = check_usage_error(capsys, tmp_path, "panda-table-circle", overrides, field="task",
                            says=("got 'sample 0 (t=0.000 s)'", "leaves the joint limits",
                                  "q4=", "at the pose (x=0.1500, y=0.0000, z=0.2000 m, r=[",
                                  "set task.q_start_deg"))
    check_same_in_library(msg, "panda-table-circle", overrides)


def test_the_identification_defaults_in_the_docs_are_the_code_defaults():
    """docs/identification.md §1's [observer.identification] block says "these are the
    defaults": each value it shows is IdentificationConfig's default (it showed
    disturbance_data = "applied" after the default became "lag-corrected")."""
    import dataclasses
    import tomllib

    from sensorless.identification import IdentificationConfig

    text = (Path(__file__).resolve().parents[1] / "docs" / "identification.md").read_text()
    block = text.split("[observer.identification]", 1)[1].split("```", 1)[0]
    shown = tomllib.loads(block.split("\n", 1)[1])
    defaults = {f.name: f.default for f in dataclasses.fields(IdentificationConfig)}
    assert shown and set(shown) <= set(defaults)
    for name, value in shown.items():
        assert value == defaults[name], name

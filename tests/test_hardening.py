"""Hardening (issue 10, items 3-9): each kind of bad input or hostile environment gets the
documented handling. CLI cases run `python -m sensorless` in a subprocess and assert the
exit status, exactly one stderr line, no traceback, no raw control character, and what is
left on disk. (Item 1, the planted numba cache: test_numba_cache_security.py.)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sensorless import ConfigError, scenarios
from sensorless.cli import main
from sensorless.configio import MAX_DEPTH, MAX_DOCUMENT_BYTES, to_dict
from sensorless.errors import MAX_VALUE_CHARS, summarise
from sensorless.outdir import output_folder
from sensorless.results import Result
from sensorless.simulate import prepare

HERE = Path(__file__).parent
SHORT = ["--set", "duration=0.2"]


def cli(*args, cwd=None, stdout=subprocess.PIPE, timeout=300):
    proc = subprocess.run([sys.executable, "-m", "sensorless", *map(str, args)], cwd=cwd,
                          stdout=stdout, stderr=subprocess.PIPE, timeout=timeout)
    out = proc.stdout.decode("utf-8", "replace") if proc.stdout is not None else ""
    return proc.returncode, out, proc.stderr.decode("utf-8", "replace")


def run_main(capsys, *args, cwd=None, monkeypatch=None):
    """The same command in-process (fast; the subprocess tests cover the real entry point):
    an exception other than the documented exits fails the test by propagating."""
    if cwd is not None:
        monkeypatch.chdir(cwd)
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_error_line(err, code, expected_code=2, starts="sensorless: error: "):
    assert code == expected_code, err
    assert err.endswith("\n") and err.count("\n") == 1, f"not one line: {err!r}"
    assert err.startswith(starts), err
    assert "Traceback" not in err
    assert not any(ord(c) < 0x20 and c != "\n" or ord(c) == 0x7F for c in err), repr(err)
    assert len(err) < 700, len(err)  # bounded whatever the input
    return err


def nothing_in(folder: Path):
    """The parent of an --out holds nothing of ours: no folder, no temporary leftovers."""
    return sorted(p.name for p in folder.iterdir()) if folder.exists() else []


# --- item 3: compare validates before anything runs --------------------------------------

@pytest.mark.parametrize("overrides, field, says", [
    (["controller.K_d=[-1,1,1]"], "controller.K_d", ()),
    (["observer.omega0=-5"], "observer.omega0", ()),
    (["duration=abc"], "duration", ()),
    (["duration=0.3"], "duration", ("more than 0.5 s",)),  # its metrics start at 0.5 s
    (["controller.switching_gain=[-1,1,1]"], "controller.switching_gain", ("sliding-mode",)),
    (["observer.momentum_gain=-1"], "observer.momentum_gain", ("momentum",)),
    (["observer.order=9"], "observer.order", ("--estimators", "compare sets")),
    (["observer.order=4"], "observer.order", ("--estimators gpi-k4",)),
    (["observer.kind=momentum"], "observer.kind", ("--estimators",)),
    (["controller.kind=pd-pi"], "controller.kind", ("--controllers",)),
    (['observer={kind="momentum"}'], "observer.kind", ("--estimators",)),  # inside a table
    (["controler.eta=1"], "controler", ("did you mean",)),
], ids=lambda x: x[0] if isinstance(x, list) else None)
def test_compare_refuses_bad_overrides_before_running(tmp_path, capsys, monkeypatch, overrides,
                                                     field, says):
    argv = ["compare", "paper-fig2-3", "--out", tmp_path / "cmp"]
    for item in overrides:
        argv += ["--set", item]
    import sensorless.compare

    monkeypatch.setattr(sensorless.compare, "run_comparison", None)  # nothing may run
    code, out, err = run_main(capsys, *argv)
    one_error_line(err, code)
    assert err.startswith(f"sensorless: error: {field}: got ")
    for fragment in says:
        assert fragment in err
    assert out == "" and nothing_in(tmp_path) == []


def test_compare_accepts_gpi_k4(tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", "paper-fig2-3", "--estimators", "gpi-k4", "gpi-k2",
                 "--set", "duration=0.6", "--out", str(out)]) == 0
    rows = (out / "comparison.csv").read_text().splitlines()
    assert rows[1].split(",")[1:5] == ["gpi-k4", "adaptive-hybrid", "true", "complete"]
    assert (out / "manifest.json").exists() and nothing_in(tmp_path) == ["cmp"]


# --- item 4: impossible --out --------------------------------------------------------------

def impossible_outs(tmp_path):
    (tmp_path / "a-file").write_text("x")
    (tmp_path / "theirs").mkdir()
    (tmp_path / "theirs" / "notes.txt").write_text("mine")
    return {
        "proc": Path("/proc/sensorless-out"),
        "sys": Path("/sys/sensorless-out"),
        "proc-deeper": Path("/proc/self/sensorless/out"),
        "name-too-long": tmp_path / ("n" * 300),
        "path-too-long": tmp_path.joinpath(*["d" * 200] * 25),
        "through-a-file": tmp_path / "a-file" / "out",
        "is-a-file": tmp_path / "a-file",
        "someone-elses-folder": tmp_path / "theirs",
        "dev-null": Path("/dev/null"),
        "root": Path("/"),
    }


@pytest.mark.parametrize("case", ["proc", "sys", "proc-deeper", "name-too-long", "path-too-long",
                                  "through-a-file", "is-a-file", "someone-elses-folder",
                                  "dev-null", "root"])
@pytest.mark.parametrize("command", ["run", "reproduce", "compare"])
def test_an_impossible_out_is_refused_before_simulating(tmp_path, monkeypatch, capsys, case, command):
    out = impossible_outs(tmp_path)[case]
    before = sorted(p.name for p in tmp_path.rglob("*"))

    def must_not_run(*args, **kwargs):
        raise AssertionError("simulated before proving --out writable")

    monkeypatch.setattr(sys.modules["sensorless.simulate"], "simulate", must_not_run)
    argv = [command] + ([] if command == "reproduce" else ["paper-fig2-3"]) + ["--out", str(out)]
    code = main(argv)
    captured = capsys.readouterr()
    one_error_line(captured.err, code)
    assert captured.err.startswith("sensorless: error: --out: got ")
    assert "cannot be written" in captured.err and captured.out == ""
    assert sorted(p.name for p in tmp_path.rglob("*")) == before  # nothing added or removed
    assert (tmp_path / "theirs" / "notes.txt").read_text() == "mine"


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_the_installed_command_refuses_proc_and_a_long_name(tmp_path):
    for out in (Path("/proc/sensorless-out"), tmp_path / ("n" * 300)):
        code, stdout, err = cli("run", "paper-fig2-3", "--out", out)
        one_error_line(err, code)
        assert "--out" in err and stdout == ""
    assert nothing_in(tmp_path) == []


@pytest.fixture
def tiny_disk(tmp_path):
    """A 64 KiB tmpfs (needs root); the in-process ENOSPC test in test_bad_input covers the
    same path where mounting is not allowed."""
    mount = tmp_path / "tiny"
    mount.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mount)],
                          capture_output=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {proc.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", str(mount)], check=True)


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_a_full_disk_while_writing_is_one_line_naming_the_file(tiny_disk):
    # the probe fits, the results (a 0.5 s run: ~200 kB of CSV) do not
    code, out, err = cli("run", "paper-fig2-3", "--set", "duration=0.5", "--out", tiny_disk / "out")
    one_error_line(err, code, expected_code=4)
    assert err.startswith(f"sensorless: error: {tiny_disk / 'out'}/")
    assert err.endswith(": cannot be written: No space left on device\n")
    assert nothing_in(tiny_disk) == []  # no half-written folder, no temporary leftovers
    # an earlier run in the folder is kept whole
    # (--no-plots: the three figures alone would not fit on the 64 KiB disk)
    assert cli("run", "paper-fig2-3", "--set", "duration=0.01", "--no-plots",
               "--out", tiny_disk / "out")[0] == 0
    before = {p.name: p.read_bytes() for p in (tiny_disk / "out").iterdir()}
    code, out, err = cli("run", "paper-fig2-3", "--set", "duration=0.5", "--out", tiny_disk / "out")
    one_error_line(err, code, expected_code=4)
    assert {p.name: p.read_bytes() for p in (tiny_disk / "out").iterdir()} == before
    assert nothing_in(tiny_disk) == ["out"]


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_a_disk_too_full_for_the_probe_is_refused_before_simulating(tiny_disk):
    (tiny_disk / "filler").write_bytes(b"\0" * (64 * 1024 - 2048))
    start = time.perf_counter()
    code, out, err = cli("run", "paper-fig2-3", "--out", tiny_disk / "out")
    one_error_line(err, code)
    assert "--out" in err and "No space left on device" in err
    assert nothing_in(tiny_disk) == ["filler"]


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
@pytest.mark.parametrize("argv", [["list"], ["run", "paper-fig2-3", "--set", "duration=0.05"]],
                         ids=["list", "run"])
def test_stdout_on_dev_full_is_one_line(tmp_path, argv):
    with open("/dev/full", "wb") as full:
        code, _, err = cli(*argv, *(["--out", tmp_path / "o"] if argv[0] == "run" else []),
                           stdout=full)
    one_error_line(err, code, expected_code=4)
    assert err == "sensorless: error: stdout: cannot be written: No space left on device\n"
    if argv[0] == "run":  # the results were written before printing
        assert Result.load(tmp_path / "o").complete


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
@pytest.mark.parametrize("argv", [["list"], ["run", "paper-fig2-3", "--set", "duration=0.05"],
                                  ["--help"]], ids=["list", "run", "help"])
def test_a_closed_stdout_pipe_ends_quietly(tmp_path, argv):
    read, write = os.pipe()
    os.close(read)  # as `sensorless list | head -1` once head has exited
    try:
        code, _, err = cli(*argv, *(["--out", tmp_path / "o"] if argv[0] == "run" else []),
                           stdout=write)
    finally:
        os.close(write)
    assert err == "" and code in (141, 0)  # --help exits through argparse
    if argv[0] != "--help":
        assert code == 141
    if argv[0] == "run":
        assert Result.load(tmp_path / "o").complete


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_list_into_head_prints_the_first_line_and_nothing_on_stderr():
    proc = subprocess.run(f"{sys.executable} -m sensorless list | head -1", shell=True,
                          capture_output=True, text=True, timeout=120)
    assert proc.stdout.startswith(scenarios.names()[0]) and proc.stdout.count("\n") == 1
    assert proc.stderr == ""


# --- item 5: unbounded input ---------------------------------------------------------------

ALIAS_BOMB = """a: &a ["x","x","x","x","x","x","x","x","x"]
b: &b [*a,*a,*a,*a,*a,*a,*a,*a,*a]
c: &c [*b,*b,*b,*b,*b,*b,*b,*b,*b]
d: &d [*c,*c,*c,*c,*c,*c,*c,*c,*c]
e: &e [*d,*d,*d,*d,*d,*d,*d,*d,*d]
f: &f [*e,*e,*e,*e,*e,*e,*e,*e,*e]
g: &g [*f,*f,*f,*f,*f,*f,*f,*f,*f]
h: &h [*g,*g,*g,*g,*g,*g,*g,*g,*g]
i: &i [*h,*h,*h,*h,*h,*h,*h,*h,*h]
"""


def hostile_files(tmp_path):
    deep = 100_000
    return {
        "toml-deep-array.toml": ("v = " + "[" * deep + "]" * deep, "nested deeper"),
        "toml-deep-inline-table.toml": ("v = " + "{a = " * 5000 + "1" + "}" * 5000, "nested deeper"),
        "toml-deep-tables.toml": ("[" + ".".join(["a"] * 200) + "]\nx = 1\n", "nested deeper"),
        "toml-just-deep-enough.toml": ("name = " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1),
                                       "nested deeper"),
        "toml-huge.toml": ("# " + "x" * (MAX_DOCUMENT_BYTES + 10) + "\n", "larger than"),
        "toml-huge-key.toml": ('"' + "k" * 500_000 + '" = 1\n', "unknown key"),
        "toml-huge-name.toml": ('name = "' + "n" * 5_000_000 + '"\n', "larger than"),
        "toml-long-name.toml": ('name = "' + "n" * 500_000 + '"\n', "letters, digits"),
        "yaml-alias-bomb.yaml": (ALIAS_BOMB, "aliases"),
        "yaml-one-alias.yaml": ("description: &d hello\nname: *d\n", "aliases"),
        "yaml-deep.yaml": ("v: " + "[" * deep + "]" * deep, "nested deeper"),
        "yaml-deep-block.yaml": ("".join(" " * i + "a:\n" for i in range(300)), "nested deeper"),
        "yaml-huge.yaml": ("# " + "x" * (MAX_DOCUMENT_BYTES + 10) + "\n", "larger than"),
    }


@pytest.mark.parametrize("name", list(hostile_files(Path("."))))
def test_hostile_documents_get_one_bounded_line(tmp_path, capsys, name):
    text, says = hostile_files(tmp_path)[name]
    path = tmp_path / name
    path.write_text(text)
    code, out, err = run_main(capsys, "run", path, "--out", tmp_path / "out")
    one_error_line(err, code)
    assert says in err and out == ""
    assert nothing_in(tmp_path) == [name]


@pytest.mark.parametrize("override, says", [
    ("controller.K_d=" + "[" * 4000 + "]" * 4000, "nested deeper"),  # beyond the recursion limit
    ("controller.K_d=" + "[" * 100_000 + "]" * 100_000, "longer than"),
    ("controller.K_d=" + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1), "nested deeper"),
    ("controller=" + "{a=" * 2000 + "1" + "}" * 2000, "nested deeper"),
    ("name=" + "n" * 100_000, "longer than"),
    ("description=" + "d" * 9_000, None),  # long but allowed: the run starts (checked below)
    ("x" * 5000 + "=1", "unknown key"),
    ("controller.eta=" + "9" * 5000, "too many digits"),  # beyond Python's int parsing limit
    ("controller.eta=" + "9" * 400, "finite number"),  # an int beyond float range
], ids=["deep-array", "huge-array", "just-too-deep", "deep-table", "long-name", "long-description",
        "long-key", "many-digits", "int-beyond-float"])
def test_hostile_overrides_get_one_bounded_line(tmp_path, capsys, override, says):
    if says is None:  # the boundary: a long description is fine
        scenarios.load("paper-fig2-3", [override])
        return
    code, out, err = run_main(capsys, "run", "paper-fig2-3", "--set", override, "--out", tmp_path / "out")
    one_error_line(err, code)
    assert says in err and nothing_in(tmp_path) == []


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_a_huge_scenario_argument_is_summarised(tmp_path):
    code, out, err = cli("run", "x" * 100_000, "--out", tmp_path / "out")  # the real argv
    one_error_line(err, code)
    assert "unknown scenario name" in err and "…" in err


def test_summarise_is_bounded_and_fast_on_an_alias_bomb_value():
    value = ["x"] * 9
    for _ in range(9):
        value = [value] * 9  # 9**10 leaves if expanded: as PyYAML builds an alias bomb
    start = time.perf_counter()
    text = summarise(value)
    assert len(text) <= MAX_VALUE_CHARS and text.endswith("…")
    message = str(ConfigError("controller.K_d", value, "expected a list of finite numbers"))
    assert time.perf_counter() - start < 1.0  # a full repr would take minutes and GBs
    assert len(message) < 200
    deep = []
    for _ in range(100_000):
        deep = [deep]
    assert len(summarise(deep)) <= MAX_VALUE_CHARS  # no RecursionError


@pytest.mark.parametrize("value, shown", [
    ("a" * 1000, "'" + "a"),
    ("\x1b[31mred\x1b[0m", "'\\x1b[31mred\\x1b[0m'"),
    ("bidi\u202eevil", "'bidi\\u202eevil'"),
    ("line\nbreak", "'line\\nbreak'"),
    (b"\x00bytes", "b'\\x00bytes'"),
    (float("nan"), "nan"),
    (10 ** 5000, "<int>"),
], ids=["long", "escape", "bidi", "newline", "bytes", "nan", "huge-int"])
def test_config_error_values_are_bounded_and_printable(value, shown):
    message = str(ConfigError("field\x1b[2J", value, "allowed\x07 text"))
    assert message.isprintable() and len(message) < 200
    assert message.startswith("field\\x1b[2J: got ") and message.endswith("; allowed\\x07 text")
    if shown is not None:
        assert shown in message


# --- item 6: numbers out of range before conversion ----------------------------------------

@pytest.mark.parametrize("override, field", [
    ("plant.parameter_change.time=1e306", "plant.parameter_change.time"),
    ("plant.parameter_change.even_factor=1e-9", "plant.parameter_change.even_factor"),
    ("plant.parameter_change.odd_factor=1e-9", "plant.parameter_change.odd_factor"),
    ("plant.parameter_change.even_factor=1e306", "plant.parameter_change.even_factor"),
    ("duration=1e306", "duration"),
    ("duration=5e-324", "duration"),
    ("control_period=5e-324", "control_period"),
    ("control_period=1e-309", "control_period"),
    ("surface.offset=1e306", "surface.offset"),
    ("trajectory.length=-1e306", "trajectory.length"),
    ("trajectory.s_start=1e306", "trajectory.s_start"),
    ("trajectory.duration=1e306", "trajectory.duration"),
    ("force.rise_time=5e-324", "force.rise_time"),
    ("force.period=1e-309", "force.period"),
    ("force.base=1e306", "force.base"),
    ("force.amplitude=-1e306", "force.amplitude"),
    ("plant.joint_coulomb=[1e306, 0, 0]", "plant.joint_coulomb"),
    ("plant.joint_friction_speed=5e-324", "plant.joint_friction_speed"),
    ("plant.contact.friction_velocity=5e-324", "plant.contact.friction_velocity"),
    ("model_error.seed=123456789012345678901234567890", "model_error.seed"),
    ("plant.substeps=9223372036854775808", "plant.substeps"),
])
def test_out_of_range_numbers_name_their_field(tmp_path, capsys, override, field):
    code = main(["run", "paper-fig2-3", "--set", override, "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    one_error_line(err, code)
    assert err.startswith(f"sensorless: error: {field}: got "), err
    assert nothing_in(tmp_path) == []


def leaves(table, prefix=""):
    for key, value in table.items():
        if isinstance(value, dict):
            yield from leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


EXTREMES = ("1e306", "-1e306", "5e-324", "0", "-1", "123456789012345678901234567890")


@pytest.mark.parametrize("name", ["paper-fig2-3", "paper-realistic"])
def test_every_numeric_field_at_extremes_gives_only_config_errors(name):
    """The attacker's sweep: every numeric leaf at each extreme; prepare either accepts it
    or raises ConfigError, with no other exception and no numpy warning on the way."""
    import warnings

    base = to_dict(scenarios.load(name))
    failures = []
    for key, default in leaves(base):
        if isinstance(default, (str, bool)):
            continue
        for x in EXTREMES:
            value = f"[{', '.join([x] * len(default))}]" if isinstance(default, list) else x
            overrides = [f"{key}={value}"] + ([] if key == "duration" else ["duration=0.2"])
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")
                    prepare(scenarios.load(name, overrides))
            except ConfigError as exc:
                assert str(exc).isprintable() and len(str(exc)) < 700
            except Exception as exc:  # noqa: BLE001 - the point is to catch anything
                failures.append(f"{overrides}: {type(exc).__name__}: {exc}")
    assert not failures, "\n".join(failures[:20])


# --- item 7: output folders as a unit --------------------------------------------------------

@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_a_saving_process_killed_at_random_moments_leaves_a_whole_run(tmp_path):
    proc = subprocess.run([sys.executable, str(HERE / "kill_while_saving.py"),
                           str(tmp_path / "out"), "40", "20261215"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    outcomes = json.loads(proc.stdout)
    versions = outcomes["versions"]
    # every one of the 40 kills left the old complete run, the new one, or (only before
    # the first save ever finished) nothing; the script checked each file's version
    assert len(versions) + outcomes["absent"] + outcomes["parked"] == 40
    assert outcomes["absent"] <= 1
    assert any(a == b for a, b in zip(versions, versions[1:]))  # kills that kept the old run
    assert len(set(versions)) > 5  # and ones after a new run was swapped in
    assert outcomes["leftovers_after_kill"] >= 5  # kills that landed in the middle of a save
    assert outcomes["leftovers_at_end"] == []  # the next write removed every leftover


def test_result_load_refuses_a_folder_that_is_incomplete_or_mixed(tmp_path):
    sys.path.insert(0, str(HERE))
    from kill_while_saving import make

    make(2).save(tmp_path / "a")
    make(4).save(tmp_path / "b")
    provenance = Result.load(tmp_path / "a").provenance
    assert provenance["v"] == 2 and len(provenance["scenario_sha256"]) == 64
    # a mix: b's arrays in a's folder
    (tmp_path / "a" / "result.npz").write_bytes((tmp_path / "b" / "result.npz").read_bytes())
    with pytest.raises(ConfigError, match="result.npz does not match manifest.json"):
        Result.load(tmp_path / "a")
    (tmp_path / "b" / "manifest.json").unlink()
    with pytest.raises(ConfigError, match="no manifest.json"):
        Result.load(tmp_path / "b")
    (tmp_path / "b" / "run.json").unlink()  # a missing file listed in the manifest
    make(4).save(tmp_path / "c")
    (tmp_path / "c" / "run.json").unlink()
    with pytest.raises(ConfigError, match="run.json does not match"):
        Result.load(tmp_path / "c")


def test_output_folder_leaves_nothing_when_the_block_fails(tmp_path):
    target = tmp_path / "new" / "deeper" / "out"
    with pytest.raises(KeyboardInterrupt):
        with output_folder(target) as tmp:
            (tmp / "half.csv").write_text("t,q1\n")
            raise KeyboardInterrupt
    assert nothing_in(tmp_path) == []  # not even the parents it created
    with output_folder(target) as tmp:
        (tmp / "whole.csv").write_text("t,q1\n0,1\n")
    assert sorted(p.name for p in target.iterdir()) == ["manifest.json", "whole.csv"]
    assert oct(target.stat().st_mode & 0o777) == oct(0o777 & ~_umask())


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_killed_reproduce_leaves_no_top_folder_marked_complete(tmp_path, monkeypatch, capsys):
    import sensorless.plots

    out = tmp_path / "paper"
    monkeypatch.setattr(scenarios, "PAPER", ("paper-fig2-3", "paper-fig4"))
    real_load = scenarios.load
    monkeypatch.setattr(scenarios, "load", lambda name, overrides=(): real_load(
        name, list(overrides) + ["duration=0.2"]))

    def killed(*args, **kwargs):
        raise KeyboardInterrupt  # the figures, after both scenarios were saved

    monkeypatch.setattr(sensorless.plots, "write_paper_figures", killed)
    assert main(["reproduce", "--out", str(out)]) == 130
    assert nothing_in(tmp_path) == []  # no top folder with complete-looking scenario folders
    monkeypatch.undo()


def test_a_diverging_reproduce_marks_its_top_folder_partial(tmp_path, monkeypatch, capsys):
    out = tmp_path / "paper"
    monkeypatch.setattr(scenarios, "PAPER", ("paper-fig2-3", "paper-fig4"))
    real_load = scenarios.load
    monkeypatch.setattr(scenarios, "load", lambda name, overrides=(): real_load(
        name, list(overrides) + ["duration=0.3", "plant.max_force=10"]))
    assert main(["reproduce", "--out", str(out)]) == 3
    err = capsys.readouterr().err
    assert "PARTIAL RUN" in err
    assert (out / "PARTIAL").read_text().startswith("PARTIAL: paper-fig2-3: diverged at t = ")
    assert sorted(p.name for p in out.iterdir()) == ["PARTIAL", "manifest.json", "paper-fig2-3"]
    assert not Result.load(out / "paper-fig2-3").complete


def test_a_rerun_replaces_an_earlier_run_with_other_files(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "paper-fig2-3", *SHORT, "--set", "plant.max_force=10", "--out", str(out)]) == 3
    assert (out / "PARTIAL").exists()
    assert main(["run", "paper-fig2-3", *SHORT, "--out", str(out)]) == 0
    assert not (out / "PARTIAL").exists() and Result.load(out).complete  # no stale marker


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_the_installed_command_gives_one_line_for_each_kind(tmp_path):
    """One case of each kind above through `python -m sensorless` (the real entry point,
    argv and stderr): compare override, hostile document, nested --set, number out of
    range, unsafe name, terminal escape."""
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(ALIAS_BOMB)
    deep = tmp_path / "deep.toml"
    deep.write_text("v = " + "[" * 100_000 + "]" * 100_000)
    named = tmp_path / "named.toml"
    named.write_text('name = "\\u001b[31mred"\n')
    cases = [
        (["compare", "paper-fig2-3", "--set", "observer.order=9"], "observer.order", "--estimators"),
        (["compare", "paper-fig2-3", "--set", "controller.K_d=[-1,1,1]"], "controller.K_d", "got"),
        (["run", bomb], "scenario", "aliases"),
        (["run", deep], "scenario", "nested deeper"),
        (["run", "paper-fig2-3", "--set", "controller.K_d=" + "[" * 4000 + "]" * 4000],
         "controller.K_d", "nested deeper"),
        (["run", "paper-fig2-3", "--set", "plant.parameter_change.time=1e306"],
         "plant.parameter_change.time", "allowed"),
        (["run", "paper-fig2-3", "--set", "plant.parameter_change.even_factor=1e-9"],
         "plant.parameter_change.even_factor", "allowed"),
        (["run", named], "name", "letters, digits"),
    ]
    for argv, field, says in cases:
        code, out, err = cli(*argv, "--out", tmp_path / "out")
        one_error_line(err, code)
        assert err.startswith(f"sensorless: error: {field}: got ") and says in err, err
        assert "\x1b" not in err and out == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bomb.yaml", "deep.toml", "named.toml"]


# --- item 9: names and terminal escapes ------------------------------------------------------

@pytest.mark.parametrize("name", ["\x1b[31mred", "a b", "über", "x/y", "..", ".", "", "a\\b",
                                  "tab\there", "name;rm -rf", "\u202eevil", "n" * 101])
def test_unsafe_scenario_names_are_refused(tmp_path, capsys, name):
    path = tmp_path / "s.toml"
    path.write_text(f"name = {json.dumps(name)}\n", encoding="utf-8")
    code, out, err = run_main(capsys, "run", path)  # the default --out is out/NAME
    one_error_line(err, code)
    assert err.startswith("sensorless: error: name: got ") and "\x1b" not in err
    assert nothing_in(tmp_path) == ["s.toml"]


@pytest.mark.parametrize("name", ["paper-fig2-3.v2", "A_b-9", "x" * 100])
def test_safe_names_are_accepted(name):
    assert scenarios.load("paper-fig2-3", [f"name={name}"]).name == name


@pytest.mark.parametrize("argv", [
    ["run", "\x1b]0;pwned\x07\x1b[2J.toml"],
    ["run", "paper-fig2-3", "--set", "controller.\x1b[31m=1"],
    ["run", "paper-fig2-3", "--set", "controller.eta=\x1b[31m"],
    ["run", "paper-fig2-3", "--out", "/proc/\x1b[31mred"],
    ["compare", "paper-fig2-3", "--estimators", "\x1b[31mred"],
])
def test_terminal_escapes_are_never_printed_raw(tmp_path, capsys, monkeypatch, argv):
    code, out, err = run_main(capsys, *argv, cwd=tmp_path, monkeypatch=monkeypatch)
    one_error_line(err, code)
    assert "\x1b" not in err + out and "\\x1b" in err
    assert nothing_in(tmp_path) == []


def test_out_edge_cases(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for out, says in (("a\0b", "NUL"), (".", "current folder"), (str(tmp_path.parent), "current folder"),
                      ("x" * 240, "folder name longer than")):
        code, _, err = run_main(capsys, "run", "paper-fig2-3", "--out", out)
        one_error_line(err, code)
        assert err.startswith("sensorless: error: --out: got ") and says in err
    assert nothing_in(tmp_path) == []
    # an earlier reproduce folder from before manifests (metrics.json, figures) is ours
    old = tmp_path / "old"
    old.mkdir()
    (old / "metrics.json").write_text("{}")
    (old / "fig2.png").write_bytes(b"png")
    assert main(["run", "paper-fig2-3", *SHORT, "--no-plots", "--out", str(old)]) == 0
    assert not (old / "fig2.png").exists() and Result.load(old).complete
    # a symlinked --out (dangling or not) becomes a real folder; no leftovers
    (tmp_path / "link").symlink_to(tmp_path / "nowhere")
    assert main(["run", "paper-fig2-3", *SHORT, "--out", str(tmp_path / "link")]) == 0
    assert Result.load(tmp_path / "link").complete and not (tmp_path / "link").is_symlink()
    capsys.readouterr()
    assert nothing_in(tmp_path) == ["link", "old"]


@pytest.mark.slow  # starts `python -m sensorless` processes (import and loop load each)
def test_sigterm_at_any_moment_leaves_no_temporary_folder(tmp_path):
    """SIGTERM (e.g. from `timeout`) cleans up as Ctrl-C does: at whatever moment it
    arrives, no hidden temporary folder is left and --out is whole or absent."""
    import signal

    for delay in (0.3, 1.0, 1.6, 2.2):
        out = tmp_path / f"o{delay}"
        proc = subprocess.Popen([sys.executable, "-m", "sensorless", "run", "paper-fig2-3",
                                 "--set", "duration=2", "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        err = proc.communicate(timeout=300)[1].decode()
        assert proc.returncode in (-signal.SIGTERM, 143, 0), err  # before main / in it / done
        if proc.returncode == 143:
            assert err == "sensorless: terminated\n"
        assert "Traceback" not in err
        assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
        if out.exists():
            assert Result.load(out).complete

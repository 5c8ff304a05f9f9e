"""timeseries.csv's appended columns and `sensorless export` (.mat read back by GNU Octave,
.h5 by h5py): the exported values are the CSV's, bit for bit, with units and provenance."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pytest

from sensorless import CRSA465, scenarios
from sensorless.cli import main
from sensorless.export import export, mat_variables
from sensorless.results import CSV_COLUMNS, csv_columns
from sensorless.simulate import simulate

# The columns timeseries.csv had before p_hat, q_des and tau_applied were appended: readers
# of the original layout index them by position, so they must stay first and in order.
ORIGINAL = ("t", "q1", "q2", "q3", "qd1", "qd2", "qd3", "qd_hat1", "qd_hat2", "qd_hat3",
            "tau1", "tau2", "tau3", "lam", "lam_hat", "lam_des", "x", "y", "phi_tool",
            "x_des", "y_des", "phi_tool_des", "phi_constraint")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """A short paper-fig4 run with a torque limit (so tau_applied differs from tau) and a
    parameter change inside it (so p_hat moves), saved as the CLI saves it."""
    scenario = scenarios.load("paper-fig4", ["duration=0.6", "plant.parameter_change.time=0.3",
                                             "actuation.torque_limit=[30.0, 30.0, 0.62]"])
    result = simulate(scenario)
    folder = tmp_path_factory.mktemp("run")
    result.save(folder)
    return result, folder


def _csv(folder):
    header = (folder / "timeseries.csv").read_text().splitlines()[0].split(",")
    data = np.loadtxt(folder / "timeseries.csv", delimiter=",", skiprows=1)
    return header, data


def test_csv_keeps_the_original_columns_and_appends_p_hat_q_des_tau_applied(saved):
    result, folder = saved
    header, data = _csv(folder)
    assert tuple(header[:len(ORIGINAL)]) == ORIGINAL
    assert tuple(header) == CSV_COLUMNS == csv_columns(3, 15)
    assert csv_columns(2, 4)[-6:] == ("p_hat3", "p_hat4", "q_des1", "q_des2",
                                      "tau_applied1", "tau_applied2")  # generated from n
    col = {name: data[:, i] for i, name in enumerate(header)}
    p_hat = np.column_stack([col[f"p_hat{i + 1}"] for i in range(15)])
    q_des = np.column_stack([col[f"q_des{j + 1}"] for j in range(3)])
    tau = np.column_stack([col[f"tau{j + 1}"] for j in range(3)])
    applied = np.column_stack([col[f"tau_applied{j + 1}"] for j in range(3)])
    # p_hat starts at the nominal vector (no model error) and adapts after the start
    np.testing.assert_array_equal(p_hat[0], CRSA465().p_nominal)
    assert np.max(np.abs(p_hat[-1] / p_hat[0] - 1)) > 1e-6
    # the run starts at rest at q_d(0) (spec §5): q1..q3 and q_des1..3 agree at t = 0
    np.testing.assert_allclose(q_des[0], data[0, 1:4], atol=1e-12)  # IK round-off
    # the drives clip at the limits; inside them they apply what was commanded
    limit = np.array([30.0, 30.0, 0.62])
    np.testing.assert_array_equal(applied, np.clip(tau, -limit, limit))
    assert np.any(np.abs(tau[:, 2]) > 0.62), "the 0.62 N m limit on joint 3 must be reached"


def test_mat_variables_are_the_csv_columns_plus_p_hat_scenario_provenance(saved):
    from scipy.io import loadmat

    result, folder = saved
    (path,) = export(folder, "mat")
    header, data = _csv(folder)
    mat = loadmat(path, squeeze_me=True, struct_as_record=False)
    for i, name in enumerate(header):
        np.testing.assert_array_equal(mat[name], data[:, i], err_msg=name)
    np.testing.assert_array_equal(mat["p_hat"], result.p_hat)
    assert mat["scenario"].observer.omega0 == 50.0
    assert mat["scenario"].plant.parameter_change.time == 0.3
    assert mat["units"].lam == "N" and mat["units"].q2 == "rad" and mat["units"].tau_applied3 == "N m"
    assert mat["provenance"].version == result.provenance["version"]
    run_json = json.loads((folder / "run.json").read_text())
    assert mat["provenance"].scenario_sha256 == run_json["provenance"]["scenario_sha256"]


@pytest.mark.skipif(shutil.which("octave-cli") is None and shutil.which("octave") is None,
                    reason="GNU Octave is not installed (.ci/run installs Debian's 'octave')")
def test_octave_reads_the_mat_file_with_the_csv_values(saved):
    result, folder = saved
    (path,) = export(folder, "mat")
    octave = shutil.which("octave-cli") or shutil.which("octave")
    # Octave reads both files itself and prints, per column, the largest difference between
    # the .mat variable and the CSV column (CSV written with 17 digits: exact round trip).
    script = f"""
        s = load('{path}');
        d = dlmread('{folder / "timeseries.csv"}', ',', 1, 0);
        for i = 1:numel(s.columns)
          printf('%s %.17g\\n', s.columns{{i}}, max(abs(s.(s.columns{{i}}) - d(:, i))));
        end
        printf('p_hat %d %d\\n', rows(s.p_hat), columns(s.p_hat));
        printf('omega0 %.17g\\n', s.scenario.observer.omega0);
        printf('limit3 %.17g\\n', s.scenario.actuation.torque_limit(3));
        printf('complete %d\\n', s.run.complete);
        printf('unit_lam %s\\n', s.units.lam);
    """
    out = subprocess.run([octave, "--no-gui", "--norc", "--quiet", "--eval", script],
                         capture_output=True, text=True, timeout=120).stdout
    values = dict(line.split(" ", 1) for line in out.strip().splitlines())
    header, _ = _csv(folder)
    for name in header:
        assert float(values[name]) == 0.0, name
    assert values["p_hat"] == f"{len(result.t)} 15"
    assert float(values["omega0"]) == 50.0 and float(values["limit3"]) == 0.62
    assert values["complete"] == "1" and values["unit_lam"] == "N"


def test_hdf5_has_the_values_units_and_provenance(saved):
    h5py = pytest.importorskip("h5py", reason="h5py is the optional 'hdf5' extra")
    result, folder = saved
    (path,) = export(folder, "hdf5")
    header, data = _csv(folder)
    with h5py.File(path, "r") as h5:
        for i, name in enumerate(header):
            np.testing.assert_array_equal(h5["timeseries"][name][()], data[:, i], err_msg=name)
        assert h5["timeseries/lam"].attrs["unit"] == "N"
        assert h5["timeseries/qd_hat1"].attrs["unit"] == "rad/s"
        np.testing.assert_array_equal(h5["p_hat"][()], result.p_hat)
        assert h5["scenario/observer"].attrs["omega0"] == 50.0
        assert h5.attrs["provenance.numpy"] == np.__version__
        assert h5.attrs["complete"]
        assert (folder / "scenario.toml").read_text() == h5.attrs["scenario_toml"]


def test_export_cli_writes_one_file_per_run_of_a_reproduce_folder(saved, tmp_path, capsys):
    _, folder = saved
    for name in ("a", "b"):
        shutil.copytree(folder, tmp_path / name)
    assert main(["export", str(tmp_path), "--format", "mat"]) == 0
    assert (tmp_path / "a" / "run.mat").is_file() and (tmp_path / "b" / "run.mat").is_file()
    assert "a/run.mat" in capsys.readouterr().out
    assert mat_variables  # the public helper the module documents


def test_export_of_a_folder_without_runs_is_a_usage_error(tmp_path, capsys):
    assert main(["export", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sensorless: error: RUN_DIR: got ") and "no saved run" in err
    assert err.count("\n") == 1 and not list(tmp_path.iterdir())


def test_h5_is_the_hdf5_format_as_users_type_the_extension(saved, tmp_path, capsys):
    h5py = pytest.importorskip("h5py", reason="h5py is the optional 'hdf5' extra")
    _, folder = saved
    out = tmp_path / "typed.h5"
    assert main(["export", str(folder), "--format", "h5", "--out", str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    (reference,) = export(folder, "hdf5", tmp_path / "reference.h5")
    with h5py.File(out, "r") as typed, h5py.File(reference, "r") as h5:
        assert sorted(typed["timeseries"]) == sorted(h5["timeseries"])
        for name in h5["timeseries"]:
            np.testing.assert_array_equal(typed["timeseries"][name][()],
                                          h5["timeseries"][name][()], err_msg=name)
        assert typed.attrs["scenario_toml"] == h5.attrs["scenario_toml"]


def test_export_help_names_h5(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["export", "--help"])
    assert exit_info.value.code == 0
    assert "h5 is the same format" in " ".join(capsys.readouterr().out.split())

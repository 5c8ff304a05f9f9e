"""A URDF file a user brings (robots.urdf's checks): every bad file is refused before the
run in one line `robot.urdf: got '...'; ...` (exit 2 from the CLI, nothing written), with
the C++ parser's own output (urdfdom writes to file descriptors 1 and 2) captured, and
the library raises the same ConfigError. The bad files are the Panda of
example-robot-data with one thing broken, so that nothing else can be the reason."""

from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

pin = pytest.importorskip("pinocchio")

from sensorless import ConfigError, scenarios  # noqa: E402
from sensorless.cli import main  # noqa: E402
from sensorless.robots.urdf import (ERD_ROBOTS, UrdfRobotConfig, captured_fds,  # noqa: E402
                                    erd_robots_dir)
from sensorless.simulate import prepare  # noqa: E402

PANDA_FILE = os.path.join(erd_robots_dir(), ERD_ROBOTS["panda"])
PANDA_TEXT = Path(PANDA_FILE).read_text()


def _panda_with(old, new, count=1):
    assert PANDA_TEXT.count(old) >= count, old
    return PANDA_TEXT.replace(old, new, count)


def _duplicate_link():
    start = PANDA_TEXT.index('<link name="panda_link3">')
    end = PANDA_TEXT.index("</link>", start) + len("</link>")
    return PANDA_TEXT[:end] + PANDA_TEXT[start:end] + PANDA_TEXT[end:]


# (file name, content, what the one line must say)
CASES = [
    ("empty.urdf", "", "an empty file"),
    ("blank.urdf", "  \n\n", "an empty file"),
    ("malformed.urdf", "<robot name='r'><link name='a'></robot", "malformed XML (unclosed token: line 1"),
    ("binary.urdf", bytes(range(256)) * 8, "a binary file"),
    ("html.urdf", "<?xml version='1.0'?><html><body/></html>", "root element is <html>"),
    ("duplicate.urdf", _duplicate_link(), "link 'panda_link3' is defined twice"),
    ("inf_origin.urdf", _panda_with('<origin rpy="0 0 0" xyz="0 0 0.333"/>',
                                    '<origin rpy="0 0 0" xyz="0 inf 0.333"/>'),
     "joint 'panda_joint1' has <origin xyz='0 inf 0.333'>"),
    ("overflow_origin.urdf", _panda_with('<origin rpy="0 0 0" xyz="0 0 0.333"/>',
                                         '<origin rpy="0 0 1e999" xyz="0 0 0.333"/>'),
     "joint 'panda_joint1' has <origin rpy='0 0 1e999'>"),
    ("nan_mass.urdf", _panda_with('<mass value="3.228604"/>', '<mass value="nan"/>'),
     "link 'panda_link3' has <mass value='nan'>"),
    ("negative_mass.urdf", _panda_with('<mass value="3.228604"/>', '<mass value="-3.2"/>'),
     "link 'panda_link3' has <mass value='-3.2'>"),
    ("nan_inertia.urdf", _panda_with('ixx="0.70337"', 'ixx="NaN"'),
     "link 'panda_link1' has <inertia ixx='NaN'>"),
    ("negative_inertia.urdf", _panda_with('izz="0.009117"', 'izz="-0.5"'),
     "negative principal moment"),
    ("nan_com.urdf", _panda_with('<origin rpy="0 0 0" xyz="0.003875 0.002081 -0.04762"/>',
                                 '<origin rpy="0 0 0" xyz="0.003875 nan -0.04762"/>'),
     "<inertial><origin xyz="),
    # well-formed XML the C++ parser refuses (with several lines on fd 2): its first
    # message is quoted
    ("unknown_child.urdf", _panda_with('<child link="panda_link1"/>', '<child link="nowhere"/>'),
     "child link [nowhere] of joint [panda_joint1] not found"),
    ("bad_joint_type.urdf", _panda_with('<joint name="panda_joint1" type="revolute">',
                                        '<joint name="panda_joint1" type="hinge">'),
     "not a URDF Pinocchio can read ("),
    ("massless_mass.urdf", _panda_with('<mass value="3.228604"/>', '<mass value="abc"/>'),
     "<mass value='abc'>"),
]


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bad_urdf")
    paths = {}
    for name, content, _ in CASES:
        path = folder / name
        (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
        paths[name] = str(path)
    return paths


def _traversal(path):
    """An example-robot-data/... name that climbs out of its robots/ folder to `path`."""
    return "example-robot-data/" + os.path.relpath(path, erd_robots_dir())


def test_panda_text_has_what_the_cases_break():
    """The Panda file still holds the fragments the cases replace (else a case would test
    the unmodified robot)."""
    for name, content, _ in CASES:
        if isinstance(content, str) and content.count("\n") > 100:
            assert content != PANDA_TEXT, name


def test_every_bad_urdf_is_one_line_in_the_library(bad_files, capfd):
    """Library: the ConfigError names robot.urdf, the file and the reason, and nothing
    reaches file descriptors 1 or 2 (the C++ parser's output is captured)."""
    for name, _, says in CASES:
        with pytest.raises(ConfigError) as info:
            UrdfRobotConfig(urdf=bad_files[name], tool_frame="panda_hand_tcp").build()
        message = str(info.value)
        assert message.startswith("robot.urdf: got '"), message
        assert says in message, (name, message)
        assert "\n" not in message
    captured = capfd.readouterr()
    assert captured.out == "" and captured.err == "", captured


def test_a_path_out_of_example_robot_data_is_refused(tmp_path):
    """`example-robot-data/../../x.urdf` is not a robot of the package, even when the
    file it reaches exists and is a valid URDF (a copy of the Panda); a path that climbs
    and comes back inside the package's robots/ folder is one of its robots."""
    copy = tmp_path / "panda.urdf"
    copy.write_text(PANDA_TEXT)
    with pytest.raises(ConfigError) as info:
        UrdfRobotConfig(urdf=_traversal(copy), tool_frame="panda_hand_tcp").build()
    assert "leaves example-robot-data's robots/ directory" in str(info.value)
    inside = "example-robot-data/panda_description/../panda_description/urdf/panda.urdf"
    arm = UrdfRobotConfig(urdf=inside, tool_frame="panda_hand_tcp",
                          locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0}).build()
    assert arm.n == 7


def test_a_joint_that_moves_no_mass_is_refused(tmp_path):
    """A chain whose last joint moves a link of mass 0 and inertia 0 has a singular H
    (the run would divide by zero): refused naming that joint; the same link with a point
    mass off the axis is accepted."""
    text = ('<robot name="r"><link name="base"/>'
            '<link name="a"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0"'
            ' iyy="0.01" iyz="0" izz="0.01"/></inertial></link>'
            '<link name="b"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0"'
            ' iyy="0" iyz="0" izz="0"/></inertial></link>'
            '<joint name="j1" type="revolute"><parent link="base"/><child link="a"/>'
            '<axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>'
            '<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>'
            '<origin xyz="0.3 0 0"/><axis xyz="0 0 1"/>'
            '<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>')
    path = tmp_path / "massless.urdf"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        UrdfRobotConfig(urdf=str(path), tool_frame="b").build()
    assert "joint 'j2' moves no mass or inertia" in str(info.value)
    # a point mass of 0.5 kg 0.1 m off j2's axis: H_22 = 0.005 kg m^2 > 0
    path.write_text(text.replace('<mass value="0"/>', '<origin xyz="0.1 0 0"/><mass value="0.5"/>'))
    assert UrdfRobotConfig(urdf=str(path), tool_frame="b").build().n == 2


def test_cli_refuses_every_bad_urdf_before_the_run(bad_files, capfd, tmp_path):
    """`sensorless run panda-table-circle --set robot.urdf=BAD`: exit 2, exactly one line
    on stderr (fd level: the C++ parser's lines would show here), nothing on stdout, no
    output folder content; and the library's prepare() raises the same message."""
    names = [(name, bad_files[name], says) for name, _, says in CASES]
    names.append(("traversal", _traversal(bad_files["nan_mass.urdf"]),
                  "leaves example-robot-data's robots/ directory"))
    for name, urdf, says in names:
        out = tmp_path / f"out_{name}"
        code = main(["run", "panda-table-circle", "--out", str(out),
                     "--set", f"robot.urdf={urdf!r}".replace("'", '"')])
        captured = capfd.readouterr()
        assert code == 2, (name, captured.err)
        assert captured.out == "", (name, captured.out)
        assert captured.err.count("\n") == 1 and "Traceback" not in captured.err, \
            (name, captured.err)
        assert re.match(r"sensorless: error: robot\.urdf: got '.*'; ", captured.err), captured.err
        assert says in captured.err, (name, captured.err)
        assert not out.exists() or not any(out.iterdir()), name
        with pytest.raises(ConfigError) as info:
            prepare(scenarios.load("panda-table-circle", [f'robot.urdf="{urdf}"']))
        assert captured.err == f"sensorless: error: {info.value}\n"


def test_captured_fds_restores_the_descriptors(capfd):
    """What C++ writes to fds 1/2 inside the block is captured and returned; what is
    written after the block reaches the real descriptors again."""
    with captured_fds() as text:
        os.write(1, b"to one\n")
        os.write(2, b"to two\n")
    os.write(2, b"after\n")
    assert text == ["to one\nto two\n"]
    assert capfd.readouterr().err == "after\n"

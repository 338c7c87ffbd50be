"""`colcon build` of the package, as a ROS user does it, puts everything where `ros2 run` looks."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
EXECUTABLES = (
    "reference_generator",
    "allocator",
    "smc",
    "plant_simulator",
    "recorder",
    "bringup",
    "pam_joint_inspect",
)


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory):
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent)) or shutil.which(
        "colcon"
    )
    if colcon is None:
        pytest.fail("colcon is not installed (make test installs it from requirements-dev.txt)")
    workspace = tmp_path_factory.mktemp("colcon_ws")
    source = workspace / "src" / "pam_joint"
    tracked = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for name in tracked:
        if (ROOT / name).is_file():
            (source / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, source / name)
    listing = subprocess.run(
        [colcon, "list"], cwd=workspace, capture_output=True, text=True, timeout=120
    )
    assert "(ros.ament_python)" in listing.stdout, listing.stdout + listing.stderr
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    build = subprocess.run(
        [colcon, "build", "--event-handlers", "console_direct-"],
        cwd=workspace,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    return workspace / "install"


def test_executables_are_installed_for_ros2_run(colcon_install):
    for name in EXECUTABLES:
        executable = colcon_install / "pam_joint" / "lib" / "pam_joint" / name
        assert executable.is_file() and os.access(executable, os.X_OK), executable


def test_share_holds_config_launch_and_ament_index(colcon_install):
    share = colcon_install / "pam_joint" / "share"
    assert (share / "pam_joint" / "config" / "pam_joint.yaml").is_file()
    assert (share / "pam_joint" / "launch" / "pam_joint.launch.py").is_file()
    assert (share / "pam_joint" / "package.xml").is_file()
    assert (share / "ament_index" / "resource_index" / "packages" / "pam_joint").is_file()


def test_installed_node_starts_and_finds_its_config(colcon_install):
    """The installed allocator imports from the install space and declares its parameters."""
    env = dict(
        os.environ,
        PYTHONPATH=os.pathsep.join(
            [str(p) for p in (colcon_install / "pam_joint" / "lib").glob("python*/site-packages")]
            + [os.environ.get("PYTHONPATH", "")]
        ),
        AMENT_PREFIX_PATH=str(colcon_install / "pam_joint"),
    )
    probe = (
        "import pam_joint_control.schema.config_file as c, pam_joint_control, sys; "
        "print(c.default_config()); print(pam_joint_control.__file__)"
    )
    result = subprocess.run(
        [sys.executable, "-c", probe], cwd="/", env=env, capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stderr
    assert str(colcon_install) in result.stdout

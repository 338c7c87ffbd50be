"""The compiled-kernel cache is keyed on every kernel source file, in every subfolder, by path."""

import shutil

from pam_joint_control.core.kernels import KERNEL_PACKAGES, SOURCE_ROOT, kernel_source_files
from pam_joint_control.core.kernels import kernel_sources_digest as digest


def _copy_tree(tmp_path):
    for package in KERNEL_PACKAGES:
        shutil.copytree(
            SOURCE_ROOT / package, tmp_path / package, ignore=shutil.ignore_patterns("__pycache__")
        )
    return tmp_path


def test_every_kernel_module_in_every_subfolder_is_keyed():
    keyed = {path.relative_to(SOURCE_ROOT).as_posix() for path in kernel_source_files()}
    # Modules that define kernels, by hand, in three folders, and the decorator's own module.
    assert {
        "pam_joint_control/core/kernels.py",
        "pam_joint_control/core/muscle.py",
        "pam_joint_control/core/force_loop.py",
        "pam_joint_sim/plant.py",
        "pam_joint_sim/pneumatics.py",
        "pam_joint_sim/air.py",
        "pam_joint_sim/batch.py",
        "pam_joint_control/bench/plant_reference.py",
    } <= keyed
    assert "pam_joint_control/graph/bringup.py" not in keyed  # no kernel there


def test_an_edit_in_a_subfolder_changes_the_key(tmp_path):
    root = _copy_tree(tmp_path)
    before = digest(root)
    muscle = root / "pam_joint_control" / "core" / "muscle.py"
    muscle.write_text(muscle.read_text() + "\n# an edit\n")
    assert digest(root) != before


def test_a_kernel_moved_to_another_folder_changes_the_key(tmp_path):
    root = _copy_tree(tmp_path)
    before = digest(root)
    (root / "pam_joint_control" / "core" / "pid.py").rename(
        root / "pam_joint_control" / "analysis" / "pid.py"
    )
    assert digest(root) != before


def test_a_module_without_kernels_does_not_change_the_key(tmp_path):
    root = _copy_tree(tmp_path)
    before = digest(root)
    bringup = root / "pam_joint_control" / "graph" / "bringup.py"
    bringup.write_text(bringup.read_text() + "\n# an edit\n")
    assert digest(root) == before

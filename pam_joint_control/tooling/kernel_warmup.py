"""Compile every kernel once, before the processes that call them start (make setup, the bringup).

The first use of a version of the kernels' sources compiles everything, which takes a while, under
a file lock, so that processes started together wait for one compile instead of each compiling
everything.

    python -m pam_joint_control.tooling.kernel_warmup
"""

from __future__ import annotations

import os

from pam_joint_control.core.kernels import (
    JIT_ENABLED,
    KERNEL_CACHE_DIR,
    KERNEL_CACHE_ROOT,
    WARM_MARKER,
    numba,
)


def prune_old_caches(max_age_s: float = 86400.0) -> list:
    """Remove the cache folders of other kernel versions; return them.

    Only those that no install has used for ``max_age_s``.
    """
    import shutil
    import time

    removed = []
    if KERNEL_CACHE_DIR is None:
        return removed
    for folder in KERNEL_CACHE_ROOT.glob("kernels-*"):
        used = [marker.stat().st_mtime for marker in folder.glob("warm-*")] or [
            folder.stat().st_mtime
        ]
        if folder != KERNEL_CACHE_DIR and time.time() - max(used) > max_age_s:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def ensure_compiled() -> None:
    """Compile every kernel once for this version of the sources and this install.

    Before nodes start, under a file lock: processes started together (a bringup's nodes, two
    bringups) wait for one compile instead of each compiling everything at once. Returns at once
    when done before.
    """
    if not JIT_ENABLED or KERNEL_CACHE_DIR is None:
        return
    import fcntl

    marker = KERNEL_CACHE_DIR / WARM_MARKER
    if not marker.exists():
        KERNEL_CACHE_DIR.mkdir(parents=True, exist_ok=True)
        with open(KERNEL_CACHE_DIR / "compile.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not marker.exists():
                warm_up()
                marker.touch()
    os.utime(marker)


def warm_up() -> None:
    """Compile (or load from the cache) every kernel the nodes and the batch loop call.

    Each with the argument types they call it with. One batch run covers every branch of the loop:
    numba compiles a function whole, and the law, the duty map and the kind of setpoint are values,
    not types.
    """
    from pam_joint_control.core.allocator import joint_setpoint_at, targets_for_setpoint
    from pam_joint_control.core.force_loop import MuscleForceLoop
    from pam_joint_control.core.muscle import MuscleGeometry
    from pam_joint_control.core.setpoints import ImpedanceSetpoint, MuscleForceSetpoint
    from pam_joint_control.core.sliding_mode import SlidingModeGains
    from pam_joint_control.schema.config_file import default_config
    from pam_joint_sim.batch import run_from_config
    from pam_joint_sim.plant import JointPlant, PlantParameters

    run_from_config(default_config(), 0.01)
    # What only the nodes call: the plant's object view, the open-loop drive, force setpoints, the
    # allocator's conversion of an impedance setpoint.
    plant = JointPlant(PlantParameters())
    plant.set_duties(0, 0.5, 0.0)
    plant.step()
    plant.read_sensors()
    MuscleForceLoop(SlidingModeGains(), MuscleGeometry()).open_loop(0.5, 1e5)
    targets_for_setpoint(
        MuscleForceSetpoint((100.0, 50.0), (0.0, 0.0)), 0.0, 400e3, MuscleGeometry()
    )
    joint_setpoint_at(ImpedanceSetpoint(0.0, 0.0, 10.0, 0.0, 6.8, 0.0), 0.0)


def main() -> int:
    if not JIT_ENABLED:
        print(
            "pam_joint kernels: JIT disabled (numba missing or PAM_JOINT_JIT=0), "
            "nothing to compile"
        )
        return 0
    import time

    started = time.perf_counter()
    ensure_compiled()
    print(
        f"pam_joint kernels compiled (or found compiled) in {KERNEL_CACHE_DIR}: "
        f"{time.perf_counter() - started:.1f} s "
        f"(numba {numba.__version__})"
    )
    for folder in prune_old_caches():
        print(f"removed the unused kernel cache {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

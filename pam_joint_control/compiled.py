"""Compilation of the core's arithmetic kernels (numba), with plain Python as the fallback.

The models, the allocator, the control laws, the duty maps and the plant are written once, as functions
of floats, small numpy arrays and NamedTuples of floats. ``@kernel`` compiles each such function with
numba (nopython, cached on disk) so that the batch loop can run whole in machine code and the nodes call
the very same code. With ``PAM_JOINT_JIT=0`` in the environment, or without numba, every kernel stays the
plain Python function it was written as: slower, same numbers (test_compiled checks both give identical
results).

Compiled code is cached next to the sources (``__pycache__``); the first import on a new install compiles
everything once (``python -m pam_joint_control.compiled`` does it ahead, ``make`` runs that).
"""
from __future__ import annotations

import os

try:
    import numba
except ImportError:   # numba is a runtime dependency; a ROS install without it runs the same code uncompiled
    numba = None

JIT_ENABLED = numba is not None and os.environ.get("PAM_JOINT_JIT", "1") != "0"


def kernel(function):
    """Compile ``function`` (nopython, cached) when JIT is enabled, else return it unchanged."""
    if not JIT_ENABLED:
        return function
    # error_model="numpy": a division by zero gives inf/nan as in numpy instead of raising; every kernel
    # checks its divisors first, so this only removes the check's cost. fastmath stays off: IEEE results,
    # the same bits as the interpreted kernels.
    return numba.njit(cache=True, error_model="numpy")(function)


def warm_up() -> float:
    """Compile (or load from the cache) every kernel the nodes and the batch loop call, with the argument
    types they call it with; return the wall seconds it took."""
    import time
    started = time.perf_counter()
    from pam_joint_control.allocator import targets_for_setpoint
    from pam_joint_control.bringup import DEFAULT_CONFIG, SCENARIOS
    from pam_joint_control.muscle import MuscleGeometry
    from pam_joint_control.muscle_controller import MuscleForceLoop
    from pam_joint_control.setpoints import MuscleForceSetpoint
    from pam_joint_control.sliding_mode import SlidingModeGains
    from pam_joint_sim.batch import run_from_config
    from pam_joint_sim.plant import JointPlant, PlantParameters
    for law in ("sliding_mode", "pid"):
        for duty_map in ("averaging", "paper"):
            overrides = {node: dict(values) for node, values in SCENARIOS["fig7_torque_stiffness"].items()}
            overrides.setdefault("smc_1", {}).update(control_law=law, duty_map=duty_map)
            run_from_config(DEFAULT_CONFIG, 0.01, overrides)
    # What only the nodes call: the plant's object view, the open-loop drive, force setpoints.
    plant = JointPlant(PlantParameters())
    plant.set_duties(0, 0.5, 0.0)
    plant.step()
    plant.read_sensors()
    MuscleForceLoop(SlidingModeGains(), MuscleGeometry()).open_loop(0.5, 1e5)
    targets_for_setpoint(MuscleForceSetpoint((100.0, 50.0), (0.0, 0.0)), 0.0, 400e3, MuscleGeometry())
    return time.perf_counter() - started


def main() -> int:
    if not JIT_ENABLED:
        print("pam_joint kernels: JIT disabled (numba missing or PAM_JOINT_JIT=0), nothing to compile")
        return 0
    print(f"pam_joint kernels compiled or loaded from the cache in {warm_up():.1f} s (numba {numba.__version__})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Compilation of the core's arithmetic kernels (numba), with plain Python as the fallback.

The models, the allocator, the control laws, the duty maps and the plant are written once, as functions
of floats, NamedTuples and one-element structured arrays (records) that hold constants and state.
``@kernel`` compiles each such function with numba (nopython, cached on disk) so that the batch loop can
run whole in machine code and the nodes call the very same code. With ``PAM_JOINT_JIT=0`` in the environment, or without numba, every kernel stays the
plain Python function it was written as: slower, same numbers (test_compiled checks both give identical
results).

Compiled code is cached on disk, in KERNEL_CACHE_DIR: one folder per version of the kernels' sources, so
that no stale machine code is ever loaded (numba checks only a function's own file, not the callees it
inlined from other files, and an index written by an older version can fail to load at all). The first use
of a version compiles everything once, about 10 s: ``ensure_compiled`` does it under a lock before a
bringup starts its nodes, ``make`` during setup.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

try:
    import numba
except ImportError:   # numba is a runtime dependency; a ROS install without it runs the same code uncompiled
    numba = None

JIT_ENABLED = numba is not None and os.environ.get("PAM_JOINT_JIT", "1") != "0"


def _kernel_sources_digest() -> str:
    """A digest of every module of the core packages that defines kernels."""
    digest = hashlib.sha1()
    root = Path(__file__).resolve().parent.parent
    for package in ("pam_joint_control", "pam_joint_sim"):
        for path in sorted((root / package).glob("*.py")):
            source = path.read_bytes()
            if b"@kernel" in source or path.name == "compiled.py":
                digest.update(path.name.encode() + b"\0" + source)
    return digest.hexdigest()[:16]


def _writable_cache_root():
    """The first of PAM_JOINT_KERNEL_CACHE, the user's cache folder and the temporary folder that can be
    written, or None (then nothing is cached: each process compiles for itself)."""
    import tempfile
    candidates = [os.environ.get("PAM_JOINT_KERNEL_CACHE")]
    try:
        candidates.append(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pam_joint")
    except (RuntimeError, KeyError):   # no home folder to be found
        pass
    candidates.append(Path(tempfile.gettempdir()) / f"pam_joint-{os.getuid()}")
    for root in filter(None, candidates):
        try:
            Path(root).mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(root, os.W_OK):
            return Path(root)
    return None


KERNEL_CACHE_ROOT = _writable_cache_root() if JIT_ENABLED else None
KERNEL_CACHE_DIR = KERNEL_CACHE_ROOT / f"kernels-{_kernel_sources_digest()}" if KERNEL_CACHE_ROOT else None
# Marks a cache folder compiled for this install (numba keeps one subfolder per source folder); touched on
# every use, so prune_old_caches can tell a cache still in use.
_WARM_MARKER = f"warm-{hashlib.sha1(str(Path(__file__).resolve().parent.parent).encode()).hexdigest()[:12]}"


def kernel(function):
    """Compile ``function`` (nopython, cached in KERNEL_CACHE_DIR) when JIT is enabled, else return it
    unchanged."""
    if not JIT_ENABLED:
        return function
    # error_model="numpy": a division by zero gives inf/nan as in numpy instead of raising (interpreted,
    # it raises); the callers keep every divisor away from zero (phi floored, time constants validated
    # positive), so this only removes the check's cost. fastmath stays off: IEEE results, the same bits
    # as the interpreted kernels.
    if KERNEL_CACHE_DIR is None:
        return numba.njit(error_model="numpy")(function)
    # numba picks a function's cache folder when it is decorated: point it at ours just for that.
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(KERNEL_CACHE_DIR)
    try:
        return numba.njit(cache=True, error_model="numpy")(function)
    finally:
        numba.config.CACHE_DIR = previous


def prune_old_caches(max_age_s: float = 86400.0) -> list:
    """Remove the cache folders of other kernel versions that no install has used for ``max_age_s``;
    return them."""
    import shutil
    import time
    removed = []
    if KERNEL_CACHE_DIR is None:
        return removed
    for folder in KERNEL_CACHE_ROOT.glob("kernels-*"):
        used = [marker.stat().st_mtime for marker in folder.glob("warm-*")] or [folder.stat().st_mtime]
        if folder != KERNEL_CACHE_DIR and time.time() - max(used) > max_age_s:
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def ensure_compiled() -> None:
    """Compile every kernel for this version of the sources and this install once, before nodes start.

    Under a file lock: processes started together (a bringup's nodes, two bringups) wait for one compile
    instead of each compiling everything at once. Returns at once when done before.
    """
    if not JIT_ENABLED or KERNEL_CACHE_DIR is None:
        return
    import fcntl
    marker = KERNEL_CACHE_DIR / _WARM_MARKER
    if not marker.exists():
        KERNEL_CACHE_DIR.mkdir(parents=True, exist_ok=True)
        with open(KERNEL_CACHE_DIR / "compile.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if not marker.exists():
                warm_up()
                marker.touch()
    os.utime(marker)


def records(array):
    """A structured array as kernels take it: itself when compiled (numba reads its elements' fields as
    attributes), else its np.recarray view (whose elements do the same in Python; numba would pass one
    about ten times slower)."""
    import numpy as np
    return array if JIT_ENABLED else array.view(np.recarray)


def scalar_fields(values) -> dict:
    """A NamedTuple's fields as record scalars: a bool stays a bool, a number becomes a float."""
    return {name: value if isinstance(value, bool) else float(value) for name, value in values._asdict().items()}


def record(*groups: dict):
    """A one-element structured array of the named scalars (float, int or bool each) of ``groups``, through
    ``records``; a name in two groups is an error (one value would silently hide the other).

    This is how the kernels take constants: a whole record passes from Python for about 0.3 us, where a
    NamedTuple of the same scalars costs several (numba types each field on every call).
    """
    import numpy as np
    fields = {}
    for group in groups:
        clash = fields.keys() & group.keys()
        if clash:
            raise ValueError(f"record: {sorted(clash)} given twice")
        fields.update(group)
    shadowed = sorted(name for name in fields if hasattr(np.record, name))
    if shadowed:   # uncompiled, a field is read as an attribute of np.record, which has these already
        raise ValueError(f"record: {shadowed} would be hidden by np.record's own attributes")
    dtype = np.dtype([(name, np.asarray(value).dtype) for name, value in fields.items()])
    return records(np.array([tuple(fields.values())], dtype=dtype))


def warm_up() -> None:
    """Compile (or load from the cache) every kernel the nodes and the batch loop call, with the argument
    types they call it with. One batch run covers every branch of the loop: numba compiles a function
    whole, and the law, the duty map and the kind of setpoint are values, not types."""
    from pam_joint_control.allocator import targets_for_setpoint
    from pam_joint_control.bringup import DEFAULT_CONFIG
    from pam_joint_control.muscle import MuscleGeometry
    from pam_joint_control.muscle_controller import MuscleForceLoop
    from pam_joint_control.setpoints import MuscleForceSetpoint
    from pam_joint_control.sliding_mode import SlidingModeGains
    from pam_joint_sim.batch import run_from_config
    from pam_joint_sim.plant import JointPlant, PlantParameters
    run_from_config(DEFAULT_CONFIG, 0.01)
    # What only the nodes call: the plant's object view, the open-loop drive, force setpoints.
    plant = JointPlant(PlantParameters())
    plant.set_duties(0, 0.5, 0.0)
    plant.step()
    plant.read_sensors()
    MuscleForceLoop(SlidingModeGains(), MuscleGeometry()).open_loop(0.5, 1e5)
    targets_for_setpoint(MuscleForceSetpoint((100.0, 50.0), (0.0, 0.0)), 0.0, 400e3, MuscleGeometry())


def main() -> int:
    if not JIT_ENABLED:
        print("pam_joint kernels: JIT disabled (numba missing or PAM_JOINT_JIT=0), nothing to compile")
        return 0
    import time
    started = time.perf_counter()
    ensure_compiled()
    print(f"pam_joint kernels compiled (or found compiled) in {KERNEL_CACHE_DIR}: {time.perf_counter() - started:.1f} s "
          f"(numba {numba.__version__})")
    for folder in prune_old_caches():
        print(f"removed the unused kernel cache {folder}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

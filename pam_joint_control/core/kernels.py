"""Compilation of the core's arithmetic kernels (numba), with plain Python as the fallback.

The models, the allocator, the control laws, the duty maps and the plant are written once, as
functions of floats, NamedTuples and one-element structured arrays (records) that hold constants
and state. ``@kernel`` compiles each such function with numba (nopython, cached on disk) so that
the batch loop can run whole in machine code and the nodes call the very same code. With
``PAM_JOINT_JIT=0`` in the environment, or without numba, every kernel stays the plain Python
function it was written as: slower, same numbers (test_compiled checks both give identical
results).

Compiled code is cached on disk, in KERNEL_CACHE_DIR: one folder per version of the kernels'
sources, so that no stale machine code is ever loaded (numba checks only a function's own file, not
the callees it inlined from other files, and an index written by an older version can fail to load
at all). The first use of a version compiles everything once: tooling/kernel_warmup.py does it
before a bringup starts its nodes and during ``make setup``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

try:
    import numba
except ImportError:
    # numba is a runtime dependency; a ROS install without it runs the same code uncompiled.
    numba = None

JIT_ENABLED = numba is not None and os.environ.get("PAM_JOINT_JIT", "1") != "0"


# The folder that holds the packages whose modules define kernels (pam_joint_control,
# pam_joint_sim).
SOURCE_ROOT = Path(__file__).resolve().parents[2]
KERNEL_PACKAGES = ("pam_joint_control", "pam_joint_sim")


def kernel_source_files(root: Path = SOURCE_ROOT) -> list:
    """Return every module, in every subfolder of the kernel packages under ``root``, with kernels.

    This module counts as one (it defines how they compile).
    """
    return [
        path
        for package in KERNEL_PACKAGES
        for path in sorted((root / package).rglob("*.py"))
        if path.name == Path(__file__).name or b"@kernel" in path.read_bytes()
    ]


def kernel_sources_digest(root: Path = SOURCE_ROOT) -> str:
    """Return a digest of the kernel source files under ``root``, each named by its path there.

    A kernel that moves to another folder, or a callee in another file that changes, gets a new
    cache folder: numba itself checks only a function's own file.
    """
    digest = hashlib.sha1()
    for path in kernel_source_files(root):
        digest.update(
            path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes() + b"\0"
        )
    return digest.hexdigest()[:16]


def _writable_cache_root():
    """Return the first writable folder among the candidates for the kernel cache, or None.

    The candidates are PAM_JOINT_KERNEL_CACHE, the user's cache folder and the temporary folder.
    With None nothing is cached: each process compiles for itself.
    """
    import tempfile

    candidates = [os.environ.get("PAM_JOINT_KERNEL_CACHE")]
    try:
        candidates.append(
            Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "pam_joint"
        )
    except (RuntimeError, KeyError):  # no home folder to be found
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
KERNEL_CACHE_DIR = (
    KERNEL_CACHE_ROOT / f"kernels-{kernel_sources_digest()}" if KERNEL_CACHE_ROOT else None
)
# Marks a cache folder compiled for this install (numba keeps one subfolder per source folder);
# touched on every use, so tooling.kernel_warmup.prune_old_caches can tell a cache still in use.
WARM_MARKER = f"warm-{hashlib.sha1(str(SOURCE_ROOT).encode()).hexdigest()[:12]}"


def kernel(function):
    """Compile ``function`` when JIT is enabled, else return it unchanged.

    Compiled code is nopython and cached in KERNEL_CACHE_DIR.
    """
    if not JIT_ENABLED:
        return function
    # error_model="numpy": a division by zero gives inf/nan as in numpy instead of raising
    # (interpreted, it raises); the callers keep every divisor away from zero (phi floored, time
    # constants validated positive), so this only removes the check's cost. fastmath stays off:
    # IEEE results, the same bits as the interpreted kernels.
    if KERNEL_CACHE_DIR is None:
        return numba.njit(error_model="numpy")(function)
    # numba picks a function's cache folder when it is decorated: point it at ours just for that.
    previous = numba.config.CACHE_DIR
    numba.config.CACHE_DIR = str(KERNEL_CACHE_DIR)
    try:
        return numba.njit(cache=True, error_model="numpy")(function)
    finally:
        numba.config.CACHE_DIR = previous


def records(array):
    """Return a structured array as kernels take it.

    That is the array itself when compiled (numba reads its elements' fields as attributes), else
    its np.recarray view (whose elements do the same in Python; numba would pass one much more
    slowly).
    """
    import numpy as np

    return array if JIT_ENABLED else array.view(np.recarray)


def scalar_fields(values) -> dict:
    """Return a NamedTuple's fields as record scalars.

    A bool stays a bool, a number becomes a float.
    """
    return {
        name: value if isinstance(value, bool) else float(value)
        for name, value in values._asdict().items()
    }


def record(*groups: dict):
    """Return a one-element structured array of the named scalars of ``groups``, via ``records``.

    Each scalar is a float, int or bool; a name in two groups is an error (one value would silently
    hide the other).

    This is how the kernels take constants: a whole record passes from Python cheaply, where a
    NamedTuple of the same scalars costs far more (numba types each field on every call).
    """
    import numpy as np

    fields = {}
    for group in groups:
        clash = fields.keys() & group.keys()
        if clash:
            raise ValueError(f"record: {sorted(clash)} given twice")
        fields.update(group)
    shadowed = sorted(name for name in fields if hasattr(np.record, name))
    # Uncompiled, a field is read as an attribute of np.record, which has these already.
    if shadowed:
        raise ValueError(f"record: {shadowed} would be hidden by np.record's own attributes")
    dtype = np.dtype([(name, np.asarray(value).dtype) for name, value in fields.items()])
    return records(np.array([tuple(fields.values())], dtype=dtype))

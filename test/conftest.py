"""Every ROS graph a test starts stays on loopback, in a DDS domain no other test session uses.

Tests live in three folders, each a marker: unit/ (no rclpy, no processes; make test-fast), ros/
(rclpy in process, or processes that are not a graph) and graph/ (real graphs).

The domain is claimed with an exclusive lock on /tmp/pam_joint_test_domain_<id>.lock,
held for the whole session, so two sessions on one machine never share one.
"""

import fcntl
import os
from pathlib import Path

import pytest
from hypothesis import settings

# Hypothesis' per-example deadline is a timing assertion, and the first example of a test may
# include compiling a kernel (pam_joint_control.core.kernels); timings belong to the benchmarks.
settings.register_profile("pam_joint", deadline=None)
settings.load_profile("pam_joint")

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
_DOMAIN_LOCKS = []  # held until the session ends: no domain is used twice in it


def _claim_domain() -> int:
    for domain in range(120, 232 - 1):  # 120-231: above the usual 0-101 range users pick by hand
        handle = open(f"/tmp/pam_joint_test_domain_{domain}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _DOMAIN_LOCKS.append(handle)
        return domain
    raise RuntimeError("no free ROS_DOMAIN_ID for this test session")


os.environ["ROS_DOMAIN_ID"] = str(_claim_domain())


def pytest_collection_modifyitems(items):
    """Each test is marked by its folder: unit, ros or graph (setup.cfg registers them)."""
    for item in items:
        folder = Path(item.path).parent.name
        if folder in ("unit", "ros", "graph"):
            item.add_marker(folder)


def pytest_sessionstart(session):
    """Compile the kernels (or load them from the cache) once, before any test or node needs them.

    Node processes started in parallel would otherwise each compile them at once.
    """
    from pam_joint_control.tooling.kernel_warmup import ensure_compiled

    ensure_compiled()


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    return int(os.environ["ROS_DOMAIN_ID"])


@pytest.fixture
def own_domain(monkeypatch) -> int:
    """Claim a DDS domain for this test alone, for a test that SIGKILLs a node.

    Fast DDS's shared memory, left behind by a process killed mid-run, can stall other participants
    of the same domain, then and later (eProsima/Fast-DDS#1144, #5469), so such a test must not
    share its domain with the tests after it. Nodes the test starts inherit it from the
    environment.
    """
    domain = _claim_domain()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    return domain


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory):
    """Run a shortened `make demo` (3 s simulated).

    The real graph in lockstep, recorded, scored and plotted.
    """
    from pam_joint_control.graph import demo

    out = tmp_path_factory.mktemp("demo") / "run"
    assert demo.main(["--duration", str(DEMO_DURATION_S), "--out", str(out)]) == 0
    return out


DEMO_DURATION_S = 3.0

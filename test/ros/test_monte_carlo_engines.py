"""The Monte Carlo's engines give the very rows of one in-process run: joblib's processes, Dask's.

A tiny sweep (3 plants x 1 controller x 2 duty maps, 0.5 s each on the physical plant) runs in
this process, on two loky workers and on a two-worker Dask LocalCluster on loopback. The
workers must not load rclpy, nor compile a kernel (the in-process run, then the disk cache,
have every kernel the sweep needs; unless another checkout's edit changed the kernels' sources
meanwhile, which gives a worker another cache folder).
"""

import json
import os

import pytest

from pam_joint_control.experiments import batch_jobs
from pam_joint_control.experiments import monte_carlo as mc
from pam_joint_control.schema.config_file import default_config

CONFIG = default_config()


@pytest.fixture(scope="module")
def jobs():
    plants, _ = mc.sample_plants(3, 5, CONFIG)
    return mc.job_grid(
        plants,
        {"configured law": {}},
        ("averaging", "paper"),
        CONFIG,
        duration_s=0.5,
        settle_s=0.2,
    )


@pytest.fixture(scope="module")
def in_process(jobs):
    """Run the sweep in this process (n_jobs=1); its rows and timings."""
    return batch_jobs.run_jobs_timed(jobs, n_jobs=1)


def _check_same_rows(rows, timings, in_process, jobs):
    reference, reference_timings = in_process
    assert json.dumps(rows) == json.dumps(reference)  # every float to the bit, in job order
    assert rows == reference
    assert [row["label"] for row in rows] == [job.label for job in jobs]
    assert [t["label"] for t in timings] == [job.label for job in jobs]
    assert {t["pid"] for t in timings}.isdisjoint({os.getpid()})
    for timing in timings:
        assert timing["rclpy_loaded"] == 0, timing
        if timing["kernel_cache"] == reference_timings[0]["kernel_cache"]:
            assert timing["kernel_compilations"] == 0, timing


def test_in_process_rows_are_finite(in_process, jobs):
    rows, timings = in_process
    assert len(rows) == len(jobs) == 6
    assert all(row["torque_rms_error_pct"] > 0.0 for row in rows)
    assert {t["pid"] for t in timings} == {os.getpid()}


def test_joblib_on_two_workers_gives_the_same_rows(in_process, jobs):
    rows, timings = batch_jobs.run_jobs_timed(jobs, n_jobs=2)
    _check_same_rows(rows, timings, in_process, jobs)


@pytest.fixture
def dask_cluster():
    """Start a two-process Dask cluster on 127.0.0.1, no dashboard; closed whatever happens."""
    distributed = pytest.importorskip(
        "distributed", reason="dask's distributed is not installed (requirements-dev.txt)"
    )
    before = _listening_sockets()
    with (
        distributed.LocalCluster(
            host="127.0.0.1",
            dashboard_address=None,
            n_workers=2,
            threads_per_worker=1,
            processes=True,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield cluster, client, before


def _listening_sockets() -> set:
    """Return (pid, ip, port) of every listening TCP socket of this process and its children."""
    import psutil

    sockets = set()
    for process in [psutil.Process(), *psutil.Process().children(recursive=True)]:
        try:
            connections = process.net_connections(kind="tcp")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        sockets |= {
            (process.pid, c.laddr.ip, c.laddr.port)
            for c in connections
            if c.status == psutil.CONN_LISTEN
        }
    return sockets


def test_dask_on_a_loopback_cluster_gives_the_same_rows(dask_cluster, in_process, jobs):
    cluster, client, listening_before = dask_cluster
    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    workers = client.scheduler_info()["workers"]
    assert len(workers) == 2 and all(a.startswith("tcp://127.0.0.1:") for a in workers)
    rows, timings = batch_jobs.run_jobs_timed(jobs, scheduler=cluster.scheduler_address)
    _check_same_rows(rows, timings, in_process, jobs)
    assert {t["pid"] for t in timings} <= set(client.run(os.getpid).values())
    opened = _listening_sockets() - listening_before  # the scheduler's, nannies', workers'
    assert opened and {ip for _, ip, _ in opened} == {"127.0.0.1"}, opened

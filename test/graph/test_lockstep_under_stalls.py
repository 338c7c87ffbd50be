"""Lockstep that no machine load can change: a stalled node leaves every step the batch loop's.

Each node kind in turn is stopped (SIGSTOP) for 0.3 s in the middle of a lockstep run, each node
its own process: shorter than the simulator's lockstep_timeout_s (0.5 s by default), the only
wall-clock limit that may act in lockstep (it declares a muscle silent, counted). Longer than the
controllers' sensor_timeout_s (0.25 s) and the allocator's old setpoint wait (0.1 s): before, those
watchdogs acted on the wall clock and a stall this long changed the valve commands.

Judged from the bag: every step of the true state, the targets and the duties is the batch loop's,
bit for bit, and no lockstep timeout was declared.

The simulator's lockstep_timeout_s is 5 s here, not 0.5. A stopped process can hold up the writers
of the others for seconds after it resumes (Fast DDS shared memory, decision 0023). Seen once in a
fresh-clone `make test`: the recorder stopped for 0.3 s, and the step then waiting got its
setpoint and targets about 2 s after the simulator sent its samples. The default timeout declared
both muscles silent meanwhile: a fault the simulator declares and counts, not a result changed by a
wall-clock wait. With 5 s such a hold-up is waited for and the run must still be the batch loop's.
"""

import pytest
from graph_runs import Graph, assert_every_step_is_the_batch_loops, stop_graphs_left_running

from pam_joint_control.analysis.bag_reader import read_bag
from pam_joint_control.schema.config_file import default_config
from pam_joint_sim.batch import run_from_config

DURATION_S = 3.0
STALL_S = 0.3
PLANT = {"plant_model": "ideal"}
SIMULATOR = {**PLANT, "lockstep_timeout_s": 5.0}


@pytest.fixture(autouse=True)
def _stop_graphs_left_running():
    yield
    stop_graphs_left_running()


@pytest.fixture(scope="module")
def batch_run():
    return run_from_config(default_config(), DURATION_S, {"plant_simulator": PLANT})


@pytest.mark.parametrize(
    "stalled", ["plant_simulator", "reference_generator", "allocator", "smc_1", "recorder"]
)
def test_a_stalled_node_leaves_the_lockstep_run_bit_identical_to_the_batch_loop(
    tmp_path, batch_run, stalled
):
    graph = Graph(tmp_path, duration_s=DURATION_S, overrides={"plant_simulator": SIMULATOR})
    graph.pause(stalled, STALL_S)
    # The stall fell inside the run (the simulator had not finished by its end): the loop met it.
    assert graph.node("plant_simulator").process.poll() is None, "the run ended before the stall"
    graph.finish()  # (the bag's completeness: every step of every topic compared, below)
    if stalled != "recorder":
        # The loop stood still for the whole stall: no sample reached the muscles' controllers
        # for longer than their sensor_timeout_s, and they only reported it.
        reported = "waiting for the simulator (lockstep)"
        assert any(reported in graph.log(name) for name in ("smc_1", "smc_2")), stalled
    bag = read_bag(graph.bag)
    status = bag.series("plant/status")
    assert status.column("lockstep_timeouts")[-1] == 0
    assert status.column("muscle_1_safe").max() == status.column("muscle_2_safe").max() == 0
    assert_every_step_is_the_batch_loops(bag, batch_run)

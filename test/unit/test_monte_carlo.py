"""The Monte Carlo's plant sampling, its table checks and its jobs, in this process.

The engines (joblib's processes, a Dask cluster) are test/ros/test_monte_carlo_engines.py's.
"""

import dataclasses
import json
import math
import sys

import numpy as np
import pytest

from pam_joint_control.experiments import batch_jobs
from pam_joint_control.experiments import monte_carlo as mc
from pam_joint_control.schema.config_file import default_config
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

CONFIG = default_config()
COUNT = 24


@pytest.fixture(scope="module")
def sampled():
    return mc.sample_plants(COUNT, 11, CONFIG)


def test_the_table_names_plant_parameters_within_their_declared_bounds():
    nominal = mc.check_distributions(CONFIG)
    assert nominal["plant_model"] == mc.PLANT_MODEL
    for d in mc.DISTRIBUTIONS:
        spec = PLANT_SIMULATOR.specs[d.name]  # KeyError: not a parameter
        low, high = d.value_range(nominal[d.name])
        assert spec.minimum <= low < high <= spec.maximum, d.name
        assert d.why
    assert "seed" not in mc.FACTOR_NAMES and len(mc.FACTOR_NAMES) == len(mc.DISTRIBUTIONS) - 1
    # The opening and closing delays are separate factors (their difference varies apart).
    assert {"plant_valve_open_delay_s", "plant_valve_close_delay_s"} <= set(mc.FACTOR_NAMES)


def test_sampling_is_reproducible_for_a_seed(sampled):
    plants, factors = sampled
    again_plants, again_factors = mc.sample_plants(COUNT, 11, CONFIG)
    assert again_plants == plants and np.array_equal(again_factors, factors)
    other_plants, other_factors = mc.sample_plants(COUNT, 12, CONFIG)
    assert other_plants != plants and not np.array_equal(other_factors, factors)
    assert json.loads(json.dumps(plants)) == plants  # plain values only


@pytest.mark.parametrize("count", (1, 2, 7, COUNT))
def test_each_factor_covers_each_stratum_exactly_once(count):
    _, factors = mc.sample_plants(count, 3, CONFIG)
    assert factors.shape == (count, len(mc.FACTOR_NAMES))
    assert ((factors >= 0.0) & (factors < 1.0)).all()
    for column in factors.T:
        assert sorted(np.floor(column * count).astype(int)) == list(range(count))


def test_every_sample_lies_within_its_stated_range_and_declared_bounds(sampled):
    plants, factors = sampled
    nominal = mc.nominal_plant(CONFIG)
    columns = {name: j for j, name in enumerate(mc.FACTOR_NAMES)}
    for plant, row in zip(plants, factors):
        assert plant["plant_model"] == "physical"
        assert set(plant) == {"plant_model", *(d.name for d in mc.DISTRIBUTIONS)}
        assert PLANT_SIMULATOR.resolve(plant)  # every declared bound holds
        for d in mc.DISTRIBUTIONS:
            value, base = plant[d.name], nominal[d.name]
            if d.kind == "relative":
                low, high = base * (1 + d.low), base * (1 + d.high)
            elif d.kind == "log_factor":
                low, high = base * d.low, base * d.high
            else:
                low, high = d.low, d.high
            assert low * (1 - 1e-12) <= value <= high * (1 + 1e-12), (d.name, value)
            if d.name in columns:
                assert value == d.value(base, row[columns[d.name]])
    seeds = [plant["seed"] for plant in plants]
    assert len(set(seeds)) == len(seeds) and all(type(seed) is int for seed in seeds)


def test_the_factors_map_to_the_whole_stated_range():
    """A log_factor is log-uniform: u = 1/2 gives the nominal; the ends are the range's ends."""
    d = next(d for d in mc.DISTRIBUTIONS if d.kind == "log_factor")
    assert d.value(1e-3, 0.5) == pytest.approx(1e-3)
    assert d.value_range(1e-3) == pytest.approx((d.low * 1e-3, d.high * 1e-3))


def _replaced(entry: str, **changes):
    return tuple(
        dataclasses.replace(d, **changes) if d.name == entry else d for d in mc.DISTRIBUTIONS
    )


@pytest.mark.parametrize(
    "table, message",
    [
        (_replaced("plant_friction_ratio", high=0.6), "leaves the declared"),
        (_replaced("plant_valve_open_delay_s", low=-1e-4), "leaves the declared"),
        (mc.DISTRIBUTIONS + (mc.DISTRIBUTIONS[0],), "appears twice"),
        (_replaced("plant_friction_ratio", name="plant_friction_rate"), "not a plant_simulator"),
        (_replaced("plant_friction_ratio", kind="normal"), "kind"),
        (_replaced("plant_friction_ratio", low=0.04), "outside"),  # the configured 0.03
        # b and L0 +-10 % (each alone declared fine) hold plants with no air left in a muscle.
        (
            _replaced("plant_working_length_m", low=-0.1, high=0.1),
            "would hold",
        ),
    ],
)
def test_a_wrong_table_is_an_error_not_clipped(table, message):
    with pytest.raises(ValueError, match=message):
        mc.sample_plants(4, 1, CONFIG, table)


def test_the_job_grid_is_plants_by_controllers_by_maps(sampled):
    plants = sampled[0][:2]
    controllers = {"sliding mode": {"control_law": "sliding_mode"}, "PID": {"control_law": "pid"}}
    jobs = mc.job_grid(plants, controllers, ("averaging", "paper"), CONFIG, 1.5, 0.5)
    assert len(jobs) == 2 * 2 * 2
    assert [job.tags for job in jobs[:3]] == [
        {"plant": 0, "controller": "sliding mode", "duty_map": "averaging"},
        {"plant": 0, "controller": "sliding mode", "duty_map": "paper"},
        {"plant": 0, "controller": "PID", "duty_map": "averaging"},
    ]
    job = jobs[-1]
    assert job.configs == (str(CONFIG),) and job.duration_s == 1.5 and job.settle_s == 0.5
    assert job.overrides["plant_simulator"] == plants[1]
    assert job.overrides["smc_1"] == {"control_law": "pid", "duty_map": "paper"}
    assert json.loads(json.dumps(dataclasses.asdict(job)))["overrides"] == job.overrides
    assert len({job.label for job in jobs}) == len(jobs)


@pytest.mark.parametrize(
    "arguments, message",
    [
        (dict(duration_s=0.5, settle_s=0.5), "no PWM period"),
        (dict(duty_maps=("exact",)), "duty map"),
        (dict(controllers={"open": {"control_law": "open_loop"}}), "closed loop"),
        (dict(reference={"mode": "muscle_force"}), "not muscle_force"),
    ],
)
def test_a_grid_that_cannot_be_scored_is_refused(sampled, arguments, message):
    grid = dict(
        plants=sampled[0][:1],
        controllers={"smc": {}},
        duty_maps=("averaging",),
        config=CONFIG,
        duration_s=1.0,
        settle_s=0.5,
    )
    with pytest.raises(ValueError, match=message):
        mc.job_grid(**{**grid, **arguments})


def test_a_job_runs_the_batch_loop_into_a_plain_row(sampled):
    (job,) = mc.job_grid(sampled[0][:1], {"smc": {}}, ("paper",), CONFIG, 0.5, 0.2)
    row = batch_jobs.run_job(job)
    assert row["label"] == job.label and row["plant"] == 0 and row["duty_map"] == "paper"
    assert all(type(value) in (str, int, float) for value in row.values())
    for name in ("torque_rms_error_pct", "stiffness_rms_error_pct", "max_pressure_kpa"):
        assert math.isfinite(row[name]) and row[name] > 0.0, name
    assert row["samples"] == 501 and row["projected_steps"] >= 0
    assert batch_jobs.run_job(job) == row  # the same numbers again, exactly
    rows, timings = batch_jobs.run_jobs_timed([job], n_jobs=1)
    assert rows == [row] and timings[0]["kernel_compilations"] == 0


def test_without_distributed_a_scheduler_fails_in_one_line(monkeypatch, sampled):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    (job,) = mc.job_grid(sampled[0][:1], {"smc": {}}, ("paper",), CONFIG, 0.5, 0.2)
    with pytest.raises(RuntimeError, match=r"dask\[distributed\]") as error:
        batch_jobs.run_jobs([job], scheduler="tcp://127.0.0.1:1")
    assert "\n" not in str(error.value)


def test_the_nominal_plant_sits_at_its_nominal_factors():
    """Each distribution gives the configured value back at nominal_factors' u."""
    config = [str(default_config())]
    nominal = mc.nominal_plant(config)
    table = [d for d in mc.DISTRIBUTIONS if d.kind != "distinct_integer"]
    for d, u in zip(table, mc.nominal_factors(config), strict=True):
        assert d.value(nominal[d.name], u) == pytest.approx(nominal[d.name], rel=1e-12), d.name

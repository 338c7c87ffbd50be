"""Dynamic stiffness from an imposed angle (dynamic_stiffness.py), on signals known by hand.

Sine runs against a spring and a Kelvin-Voigt joint, step runs against a spring-damper and a
relaxing (standard linear solid) joint, the frequency finder, and a bag: in memory (the eq 1
muscles at fixed pressures, whose lock-in stiffness is eq 6's) and written to disk for the
inspector's ``stiffness`` subcommand.
"""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from pam_joint_control.analysis import inspector
from pam_joint_control.analysis.bag_reader import (
    RUN_DESCRIPTION_KEY,
    BagContents,
    BagError,
    TopicSeries,
)
from pam_joint_control.analysis.dynamic_stiffness import (
    dominant_frequency_hz,
    rig_signals,
    stiffness_at_frequency,
    stiffness_from_bag,
    stiffness_from_steps,
)
from pam_joint_control.core.muscle import (
    MuscleGeometry,
    force_per_pressure,
    joint_stiffness,
    muscle_lengths,
    muscle_stiffness,
)
from pam_joint_msgs_py.topics import MUSCLE_SENSORS_LAYOUT

DT = 1e-3  # 1 kHz, the control rate


def _sine_run(frequency_hz=2.0, duration_s=10.0, offset_rad=0.1, amplitude_rad=0.05):
    t = np.arange(0.0, duration_s, DT)
    omega = 2.0 * math.pi * frequency_hz
    angle = offset_rad + amplitude_rad * np.sin(omega * t)
    rate = amplitude_rad * omega * np.cos(omega * t)
    return t, angle, rate


def test_pure_spring_gives_k_and_zero_phase():
    k, noise = 8.0, 0.02
    t, angle, _ = _sine_run()
    torque = 1.5 - k * angle + noise * np.random.default_rng(3).standard_normal(t.size)
    result = stiffness_at_frequency(t, angle, torque, 2.0, start_s=1.0)
    # Lock-in noise on |K|: noise sqrt(2/N) / A = 0.02 * sqrt(2/9000) / 0.05 = 0.006 N m/rad.
    assert result.magnitude_nm_per_rad == pytest.approx(k, abs=0.03)
    assert result.storage_nm_per_rad == pytest.approx(k, abs=0.03)
    assert result.loss_nm_per_rad == pytest.approx(0.0, abs=0.03)
    assert result.phase_deg == pytest.approx(0.0, abs=0.2)
    assert result.periods == 17  # whole periods of 0.5 s in [1, 9.999] s
    assert result.angle_amplitude_rad == pytest.approx(0.05, rel=1e-9)
    assert result.torque_amplitude_nm == pytest.approx(k * 0.05, rel=0.01)
    assert result.angle_residual_rms_rad < 1e-12
    assert result.torque_residual_rms_nm == pytest.approx(noise, rel=0.05)


def test_kelvin_voigt_gives_its_magnitude_and_phase():
    k, c, frequency = 5.0, 0.3, 3.0
    omega = 2.0 * math.pi * frequency
    t, angle, rate = _sine_run(frequency)
    torque = -(k * angle + c * rate) + 0.01 * np.random.default_rng(4).standard_normal(t.size)
    result = stiffness_at_frequency(t, angle, torque, frequency, start_s=0.5)
    assert result.magnitude_nm_per_rad == pytest.approx(math.hypot(k, c * omega), rel=2e-3)
    assert result.phase_deg == pytest.approx(math.degrees(math.atan2(c * omega, k)), abs=0.2)
    assert result.storage_nm_per_rad == pytest.approx(k, rel=2e-3)
    assert result.loss_nm_per_rad == pytest.approx(c * omega, rel=2e-3)
    assert result.complex_nm_per_rad == pytest.approx(complex(k, c * omega), rel=2e-3)


def test_only_whole_periods_after_start_count():
    k = 4.0
    t, angle, _ = _sine_run(duration_s=6.0)
    torque = -k * angle
    torque[t < 1.0] = 50.0  # a transient the fit must not see
    result = stiffness_at_frequency(t, angle, torque, 2.0, start_s=1.0)
    assert result.magnitude_nm_per_rad == pytest.approx(k, rel=1e-9)
    assert result.phase_deg == pytest.approx(0.0, abs=1e-7)
    with pytest.raises(ValueError, match="less than one whole period"):
        stiffness_at_frequency(t, angle, torque, 2.0, start_s=5.7)


def test_dominant_frequency_of_a_noisy_offset_sine_with_drift():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 8.0, DT)
    for frequency in (0.37, 2.0, 7.3, 41.0):
        # Three periods and more, on an offset that drifts by 0.16 rad over the record.
        signal = 0.3 + 0.02 * t + 0.05 * np.sin(2 * math.pi * frequency * t + 1.0)
        # The spectrum's bin is 1/8 Hz (a third of 0.37 Hz); refined to the exact frequency.
        assert dominant_frequency_hz(t, signal) == pytest.approx(frequency, rel=1e-7)
        # With noise (SNR 10 a sample) its Cramer-Rao deviation is 1.1e-4 Hz (3e-4 at 0.37 Hz).
        found = dominant_frequency_hz(t, signal + 0.005 * rng.standard_normal(t.size))
        assert found == pytest.approx(frequency, abs=5e-4)
    # Jittered stamps (+-0.3 ms) go through the uniform grid and the exact sine fit.
    jittered = np.sort(t + rng.uniform(-3e-4, 3e-4, t.size))
    signal = 0.05 * np.sin(2 * math.pi * 2.6 * jittered)
    assert dominant_frequency_hz(jittered, signal) == pytest.approx(2.6, rel=1e-6)
    with pytest.raises(ValueError, match="does not oscillate"):
        dominant_frequency_hz(t, np.full(t.size, 0.2))


def _smoothed_steps(t, steps, settle_s):
    """Angle and its rate: each step (time, size) approached as 1 - exp(-t / settle_s)."""
    angle, rate = np.full(t.size, 0.1), np.zeros(t.size)
    for start, size in steps:
        after = t >= start
        decay = np.exp(-(t[after] - start) / settle_s)
        angle[after] += size * (1.0 - decay)
        rate[after] += size / settle_s * decay
    return angle, rate


STEPS = [(1.0, 0.1), (2.0, -0.15), (3.0, 0.05), (4.0, 0.1)]


def test_steps_on_a_spring_damper_give_k_at_long_delays():
    k, c, settle_s = 4.0, 0.05, 0.004
    t = np.arange(0.0, 4.3, DT)
    angle, rate = _smoothed_steps(t, STEPS, settle_s)
    torque = 0.5 - (k * angle + c * rate)
    noisy = torque + 0.002 * np.random.default_rng(6).standard_normal(t.size)
    result = stiffness_from_steps(t, angle, noisy, delays_s=(0.05, 0.5), average_s=0.01)
    # Each step is timed at the first sample past halfway: 3 ms after its start (ln 2 * 4 ms).
    assert result.step_time_s == pytest.approx([s + 0.003 for s, _ in STEPS], abs=1e-9)
    # 0.5 s after the last step runs past the data's end.
    assert np.isnan(result.stiffness_nm_per_rad[3, 1])
    # Noise of a change: 0.002 N m over 11 samples and over the 51 of the baseline, 0.0007 N m;
    # over the smallest step (0.05 rad) 0.014 N m/rad.
    finite = result.stiffness_nm_per_rad[np.isfinite(result.stiffness_nm_per_rad)]
    assert finite.size == 7 and finite == pytest.approx(k, abs=0.04)
    assert result.median_nm_per_rad() == pytest.approx([k, k], abs=0.02)
    assert result.angle_change_rad[:, 0] == pytest.approx([0.1, -0.15, 0.05, 0.1], rel=1e-3)

    # Noise free, nearest sample: 5 ms after the crossing (8 ms after the start, u) the damper
    # still adds c * rate / angle change = c e^(-u/tau) / (tau (1 - e^(-u/tau))).
    exact = stiffness_from_steps(t, angle, torque, delays_s=(0.005,), average_s=0.0)
    decay = math.exp(-0.008 / settle_s)
    expected = k + c * decay / (settle_s * (1.0 - decay))
    assert expected == pytest.approx(5.956, abs=1e-3)  # 4 + 0.05 e^-2 / (4 ms (1 - e^-2))
    assert exact.stiffness_nm_per_rad[:, 0] == pytest.approx(expected, rel=1e-9)


def test_steps_on_a_relaxing_joint_show_fast_and_slow_stiffness():
    # Standard linear solid: after a step d theta the torque is -(k_slow + k_fast e^(-t/tau)) d.
    k_slow, k_fast, tau = 3.0, 6.0, 0.05
    t = np.arange(0.0, 5.0, DT)
    index = np.arange(t.size)
    angle, torque = np.full(t.size, -0.2), np.full(t.size, 2.0)
    for first, size in ((1000, 0.08), (2500, -0.12), (4000, 0.04)):
        after = index >= first
        angle[after] += size
        torque[after] -= size * (k_slow + k_fast * np.exp(-(t[after] - t[first]) / tau))
    result = stiffness_from_steps(t, angle, torque, average_s=0.0)
    assert result.step_time_s == pytest.approx([1.0, 2.5, 4.0], abs=1e-12)
    expected = k_slow + k_fast * np.exp(-np.array([0.005, 0.05, 0.5]) / tau)
    # 9.43, 5.21, 3.00 N m/rad: fast intrinsic stiffness, then the slow one.
    assert result.stiffness_nm_per_rad[:2] == pytest.approx(np.tile(expected, (2, 1)), rel=1e-9)
    assert result.stiffness_nm_per_rad[2] == pytest.approx(expected, rel=1e-9)
    assert result.median_nm_per_rad() == pytest.approx(expected, rel=1e-9)


def test_no_step_in_a_constant_angle():
    t = np.arange(0.0, 1.0, DT)
    result = stiffness_from_steps(t, np.full(t.size, 0.3), np.zeros(t.size))
    assert result.step_time_s.size == 0 and result.stiffness_nm_per_rad.shape == (0, 3)
    assert np.isnan(result.median_nm_per_rad()).all()


# Bags: the eq 1 muscles at fixed pressures, the angle imposed as a sine.
GEOMETRY = MuscleGeometry(pulley_radius_m=0.03)
PRESSURES_PA = (300e3, 200e3)
ANGLE_OFFSET_RAD = 0.1


def _muscle_forces(angle):
    lengths = muscle_lengths(angle, GEOMETRY)
    return [force_per_pressure(length, GEOMETRY) * p for length, p in zip(lengths, PRESSURES_PA)]


def _eq6_stiffness():
    lengths = muscle_lengths(ANGLE_OFFSET_RAD, GEOMETRY)
    stiffness = [muscle_stiffness(p, length, GEOMETRY) for p, length in zip(PRESSURES_PA, lengths)]
    return joint_stiffness(stiffness[0], stiffness[1], GEOMETRY)


def _rig_run(frequency_hz, duration_s=6.0, noise_n=0.5):
    t, angle, _ = _sine_run(frequency_hz, duration_s, ANGLE_OFFSET_RAD, 0.05)
    rng = np.random.default_rng(7)
    forces = [f + noise_n * rng.standard_normal(t.size) for f in _muscle_forces(angle)]
    stamps = 1_700_000_000_000_000_000 + np.round(t * 1e9).astype(np.int64)
    return stamps, angle, forces


def _model():
    return {"pulley_radius_m": GEOMETRY.pulley_radius_m}


def test_bag_stiffness_is_eq6_of_the_muscles_at_fixed_pressures():
    stamps, angle, forces = _rig_run(1.7)
    topics = {
        "/joint_states": TopicSeries(
            stamps,
            stamps,
            np.column_stack([angle, np.zeros(angle.size), np.zeros(angle.size)]),
            ("position", "velocity", "effort"),
        )
    }
    for i, force in zip((1, 2), forces):
        values = np.column_stack([np.full(force.size, PRESSURES_PA[i - 1]), force])
        topics[f"/muscle_{i}/sensors"] = TopicSeries(
            stamps, stamps, values, ("pressure_pa", "force_n")
        )
    bag = BagContents(Path("synthetic"), topics=topics, description={"model": _model()})
    run = rig_signals(bag)
    assert run.time_s[0] == 0.0 and run.time_s[-1] == pytest.approx(6.0 - DT)
    assert run.torque_nm == pytest.approx(0.03 * (forces[0] - forces[1]))
    result = stiffness_from_bag(bag, start_s=0.5)
    # The torque is quadratic in theta (eq 1): the square adds only DC and the second harmonic,
    # so the fundamental's stiffness is eq 6's at the mean angle, 21.9 N m/rad here.
    assert _eq6_stiffness() == pytest.approx(21.86, abs=0.01)
    assert result.frequency_hz == pytest.approx(1.7, rel=1e-4)
    assert result.magnitude_nm_per_rad == pytest.approx(_eq6_stiffness(), rel=2e-3)
    assert result.phase_deg == pytest.approx(0.0, abs=0.3)
    del topics["/muscle_2/sensors"]
    with pytest.raises(BagError, match="muscle_2/sensors missing"):
        stiffness_from_bag(bag)


def _write_rig_bag(path, frequency_hz):
    stamps, angle, forces = _rig_run(frequency_hz, duration_s=4.0)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    joint_state = typestore.types["sensor_msgs/msg/JointState"]
    header = typestore.types["std_msgs/msg/Header"]
    time = typestore.types["builtin_interfaces/msg/Time"]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        writer.set_custom_data(RUN_DESCRIPTION_KEY, json.dumps({"model": _model()}))
        states = writer.add_connection(
            "/joint_states", "sensor_msgs/msg/JointState", typestore=typestore
        )
        sensors = [
            writer.add_connection(
                f"/muscle_{i}/sensors", "std_msgs/msg/Float64MultiArray", typestore=typestore
            )
            for i in (1, 2)
        ]
        for k, stamp in enumerate(stamps.tolist()):
            message = joint_state(
                header=header(stamp=time(sec=stamp // 10**9, nanosec=stamp % 10**9), frame_id=""),
                name=["joint"],
                position=np.array([angle[k]]),
                velocity=np.array([0.0]),
                effort=np.array([0.0]),
            )
            writer.write(
                states, stamp, typestore.serialize_cdr(message, "sensor_msgs/msg/JointState")
            )
            for i, connection in enumerate(sensors):
                payload = MUSCLE_SENSORS_LAYOUT.serialize(stamp, (PRESSURES_PA[i], forces[i][k]))
                writer.write(connection, stamp, payload)


def test_inspector_stiffness_prints_one_row_per_bag(tmp_path, capsys):
    for name, frequency in (("slow", 0.8), ("fast", 4.0)):
        _write_rig_bag(tmp_path / name, frequency)
    assert inspector.main(["stiffness", str(tmp_path / "slow"), str(tmp_path / "fast")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:3] == ["bag", "frequency", "[Hz]"]
    rows = {Path(line.split()[0]).name: line.split() for line in lines[2:]}
    assert set(rows) == {"slow", "fast"}
    for name, frequency in (("slow", 0.8), ("fast", 4.0)):
        assert float(rows[name][1]) == pytest.approx(frequency, rel=1e-3)
        assert float(rows[name][2]) == pytest.approx(_eq6_stiffness(), rel=5e-3)
        assert abs(float(rows[name][3])) < 0.5  # phase [deg]
    assert inspector.main(["stiffness", str(tmp_path / "missing")]) == 2
    assert "pam_joint_inspect stiffness: " in capsys.readouterr().err

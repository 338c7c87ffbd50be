"""Each controller node's parameters and the recorder's, and their conversions into core values.

They are declared once (see parameters.py); tooling/reference_tables.py writes them into
docs/parameters.md.
"""

from __future__ import annotations

from pam_joint_control.core.duty_maps import DUTY_MAPS
from pam_joint_control.core.external_commands import COMMAND_SOURCES
from pam_joint_control.core.force_loop import MuscleForceLoop, ValveTimingModel
from pam_joint_control.core.joint_names import default_joint_name
from pam_joint_control.core.muscle import MuscleGeometry
from pam_joint_control.core.paper_sliding_mode import PaperSlidingModeGains
from pam_joint_control.core.pid import PidGains
from pam_joint_control.core.references import REFERENCE_KINDS
from pam_joint_control.core.setpoints import SETPOINT_MODES
from pam_joint_control.core.sliding_mode import SlidingModeGains
from pam_joint_control.core.supervision import SAFE_VALVE_STATES
from pam_joint_control.schema.parameters import ParameterSchema
from pam_joint_control.schema.parameters import ParameterSpec as P

# The controller's model of the joint (allocator and both force loops).
MODEL = (
    P(
        "braid_length_m",
        0.24,
        "m",
        "strand length b of the braid (Table I, printed h)",
        0.01,
        2.0,
        read_only=True,
    ),
    P(
        "braid_turns",
        1.4,
        "-",
        "turns n of one strand around the muscle (Table I)",
        0.1,
        20.0,
        read_only=True,
    ),
    P("pulley_radius_m", 0.024, "m", "joint pulley radius r (Table I)", 1e-3, 1.0, read_only=True),
    P(
        "working_length_m",
        0.20,
        "m",
        "muscle length L0 at joint angle 0; makes Fig. 6/7 feasible",
        0.01,
        2.0,
        read_only=True,
    ),
    P(
        "supply_pressure_pa",
        400e3,
        "Pa",
        "supply pressure Ps (Table I: 400 kPa)",
        1e3,
        2e6,
        read_only=True,
    ),
)

# Mode impedance takes its feed-forward torque T_ff from the torque reference, its stiffness S_d
# from the stiffness one and its equilibrium angle theta_d from the angle one (within +-3 rad, as
# the simulator's test-rig angles).
_SIGNALS = []
for _name, _kind, _offset, _amplitude, _unit, _low, _high in (
    ("torque", "sine", 6.8, 1.0, "N m", -200.0, 200.0),
    ("stiffness", "sine", 5.0, 0.5, "N m/rad", -1e3, 1e3),
    ("force_1", "sine", 440.0, 50.0, "N", -1e4, 1e4),
    ("force_2", "constant", 0.0, 0.0, "N", -1e4, 1e4),
    ("excitation_1", "stepped_sine", 0.75, 0.1, "duty", 0.0, 1.0),
    ("excitation_2", "constant", 0.0, 0.0, "duty", 0.0, 1.0),
    ("angle", "constant", 0.0, 0.05, "rad", -3.0, 3.0),
):
    _SIGNALS += [
        P(f"{_name}_kind", _kind, "", f"shape of the {_name} reference", choices=REFERENCE_KINDS),
        P(
            f"{_name}_offset",
            _offset,
            _unit,
            f"{_name} offset (start level for smooth_step)",
            _low,
            _high,
        ),
        P(
            f"{_name}_amplitude",
            _amplitude,
            _unit,
            f"{_name} amplitude (step height for smooth_step)",
            _low,
            _high,
        ),
        P(
            f"{_name}_frequency_hz",
            0.1 if _kind == "stepped_sine" else 1.5,
            "Hz",
            f"{_name} frequency (chirp, stepped_sine: start frequency)",
            0.0,
            100.0,
        ),
    ]

# How a node pairs its inputs, and which joint of a sensor_msgs/JointState is its own: for the
# nodes that read several input topics or a JointState (the simulator has its own joint_name).
INPUT_SYNC_CHOICES = ("exact", "latest")
INPUT_SYNC = P(
    "input_sync",
    "latest",
    "",
    "exact: a step waits for the inputs of its own stamp (lockstep; the bringup sets it), and "
    "only the simulator, which waits for the duties, gives up on a silent muscle; "
    "latest: a step uses the newest of each input (real time, or a sim-time stack whose /clock "
    "and setpoints come from other nodes, whose driver does not wait)",
    choices=INPUT_SYNC_CHOICES,
    read_only=True,
)
JOINT_NAME = P(
    "joint_name",
    "",
    "",
    "this joint's name in sensor_msgs/JointState; a message without it is ignored and counted "
    "('': the namespace's last part, 'joint' at the root)",
    read_only=True,
)

# The managed (lifecycle) controllers: ros/managed_node.py.
AUTOSTART = P(
    "autostart",
    True,
    "",
    "configure and activate this managed node at start (plain ros2 run); false: it starts "
    "unconfigured and publishes nothing until a supervisor (the bringup) configures and "
    "activates it through its lifecycle services",
    read_only=True,
)

REFERENCE_GENERATOR = ParameterSchema(
    (
        AUTOSTART,
        INPUT_SYNC,
        JOINT_NAME,
        P(
            "mode",
            "torque_stiffness",
            "",
            "joint torque/stiffness (Fig. 7), per-muscle force (Fig. 6), "
            "open_loop: valve excitation u per muscle for identification "
            "(Fig. 5; the smc nodes in open_loop), or impedance: equilibrium angle, stiffness "
            "and feed-forward torque (the angle, stiffness and torque references)",
            choices=SETPOINT_MODES,
            read_only=True,
        ),
        P(
            "rate_hz",
            1000.0,
            "Hz",
            "input_sync latest: publish rate (wall-clock wake-ups, stamped with the node's clock, "
            "sim time under use_sim_time; never two with one stamp); exact: one setpoint per "
            "joint_states sample of joint_name, stamped with it",
            1.0,
            10000.0,
            read_only=True,
        ),
        P(
            "command_source",
            "generator",
            "",
            "generator: the built-in references below; external: the latched command from "
            "command/joint_trajectory, command/joint_state and command/array (the newest on any "
            "of them wins; modes torque_stiffness and impedance; docs/topics.md). A trajectory "
            "is sampled at its arrival on its own time base (one under way starts where it is "
            "now; one that ended up to 0.5 s ago applies its last point at once, one that ended "
            "longer ago, or with a point over 600 s ahead, is rejected: a stamp of another "
            "clock?); every rate a command implies, its segments' slopes from the setpoint at "
            "arrival on too, is within 20 rad/s, 1e4 N m/(rad s), 1e4 N m/s, else it is rejected "
            "(counted, the last good one stays); a JointState's velocities are checked, not "
            "applied (a latched value stands still, rate 0). Commands that come while the node "
            "is not active are ignored (counted: commands_ignored_inactive); each activation "
            "starts with no command",
            choices=COMMAND_SOURCES,
            read_only=True,
        ),
        P(
            "command_timeout_s",
            0.0,
            "s",
            "external: dead-man; no new command for this long after the last one (and after its "
            "last trajectory point) stops publishing, so the allocator holds its last setpoint "
            "setpoint_hold_s then ramps to safe, and diagnostics say ERROR until a new command is "
            "accepted (raising this or setting it to 0 does not bring a tripped command back); "
            "tested against the node's clock when publishing, in either input_sync (not against "
            "the joint_states stamps); 0: latch the last command forever",
            0.0,
            3600.0,
        ),
        P(
            "command_stiffness_nm_per_rad",
            5.0,
            "N m/rad",
            "external: S_d until a command gives one (a command without the stiffness "
            "pseudo-joint keeps the last commanded S_d)",
            0.0,
            1e3,
        ),
        P(
            "command_feedforward_torque_nm",
            0.0,
            "N m",
            "external, impedance: T_ff until a command gives one (a command without the joint's "
            "effort keeps the last commanded T_ff)",
            -200.0,
            200.0,
        ),
        P(
            "stiffness_joint_name",
            "",
            "",
            "external: the pseudo-joint whose position is S_d in JointTrajectory and JointState "
            "commands ('': joint_name + '_stiffness')",
            read_only=True,
        ),
        P("end_frequency_hz", 5.0, "Hz", "chirp and stepped_sine end frequency", 0.0, 100.0),
        P("sweep_steps", 9, "-", "stepped_sine: number of log-spaced frequencies", 1, 200),
        P(
            "sweep_settle_s",
            0.5,
            "s",
            "stepped_sine: time left at each new frequency before it is measured",
            0.0,
            100.0,
        ),
        P(
            "sweep_min_measure_s",
            2.0,
            "s",
            "stepped_sine: measure each frequency for whole periods, at least this long",
            0.0,
            1e4,
        ),
        P("start_s", 0.5, "s", "smooth_step and stepped_sine start time", 0.0, 1e6),
        P("duration_s", 10.0, "s", "chirp sweep duration, smooth_step rise time", 0.0, 1e6),
    ),
    _SIGNALS,
)

ALLOCATOR = ParameterSchema(
    MODEL,
    (
        AUTOSTART,
        INPUT_SYNC,
        JOINT_NAME,
        P(
            "mode",
            "torque_stiffness",
            "",
            "which setpoint topic drives the targets (impedance: impedance_setpoint, turned "
            "into torque S_d (theta_d - theta) + T_ff and stiffness S_d at the measured angle)",
            choices=SETPOINT_MODES,
            read_only=True,
        ),
        P(
            "setpoint_timeout_s",
            0.05,
            "s",
            "a setpoint older than this (in stamp time) is stale",
            1e-3,
            10.0,
        ),
        P(
            "setpoint_hold_s",
            0.5,
            "s",
            "a stale setpoint is held this long, then ramped to the safe one",
            0.0,
            60.0,
        ),
        P(
            "safe_ramp_s",
            2.0,
            "s",
            "duration of the ramp to the safe setpoint, and the longest blend back to "
            "fresh ones (after a shorter outage: as long as it lasted)",
            1e-3,
            60.0,
        ),
        P(
            "safe_torque_nm",
            0.0,
            "N m",
            "safe joint torque when setpoints stop (torque_stiffness, impedance)",
            -200.0,
            200.0,
        ),
        P(
            "safe_stiffness_nm_per_rad",
            2.0,
            "N m/rad",
            "safe joint stiffness when setpoints stop (torque_stiffness, impedance)",
            0.0,
            1e3,
        ),
        P(
            "measurement_timeout_s",
            0.5,
            "s",
            "no joint_states for this long (wall): diagnostics STALE",
            1e-3,
            60.0,
        ),
    ),
)

# sliding_mode: the paper's law (eq 14-19); pid: the baseline of its refs [13]-[15] (pid.py);
# open_loop: no law, u from the reference generator's excitation (identification, Fig. 5).
CONTROL_LAWS = ("sliding_mode", "pid", "paper_sliding_mode", "open_loop")

SMC = ParameterSchema(
    MODEL,
    (
        AUTOSTART,
        INPUT_SYNC,
        JOINT_NAME,
        P(
            "muscle_index",
            1,
            "-",
            "which muscle this controller drives (1 flexor, 2 extensor)",
            1,
            2,
            read_only=True,
        ),
        P(
            "control_law",
            "sliding_mode",
            "",
            "sliding_mode (eq 14'-19), pid (baseline), paper_sliding_mode (eq 14-19 as "
            "printed, baseline) or open_loop (u from muscle_<i>/excitation)",
            choices=CONTROL_LAWS,
            read_only=True,
        ),
        P(
            "time_constant_s",
            0.1,
            "s",
            "tau of the average valve model, eq 12 (Table I)",
            1e-3,
            10.0,
        ),
        P("switching_gain", 0.1, "duty", "lambda of eq 19 (Table I)", 0.0, 1.0),
        P(
            "smoothing_factor_per_pa",
            1e-4,
            "1/Pa",
            "Y of eq 19; 1/Y is the boundary layer",
            0.0,
            1.0,
        ),
        P(
            "integral_time_s",
            0.02,
            "s",
            "T_i weighting the force-error integral of the surface, eq 14' (tuned, "
            "make reproduce)",
            1e-4,
            100.0,
        ),
        P(
            "rate_feedforward",
            True,
            "",
            "sliding_mode: keep tau dPd/dt in u_eq (eq 17'); false drops it as eq 17 does",
        ),
        P(
            "paper_smoothing_factor",
            0.01,
            "1/unit",
            "paper_sliding_mode: Y of eq 19 per paper_pressure_unit_pa (Table I: 0.01)",
            0.0,
            1e3,
        ),
        P(
            "paper_pressure_unit_pa",
            1e3,
            "Pa",
            "paper_sliding_mode: the unit its pressures are written in (1000: kPa, 1: Pa); the "
            "printed law depends on it and Table I does not say",
            1.0,
            1e6,
        ),
        P(
            "pid_proportional_gain_per_pa",
            2e-5,
            "1/Pa",
            "PID: Kp, duty per Pa of pressure-equivalent force error (tuned, make reproduce)",
            0.0,
            1.0,
        ),
        P(
            "pid_integral_time_s",
            0.005,
            "s",
            "PID: integral time T_i (0: no integral)",
            0.0,
            100.0,
        ),
        P(
            "pid_derivative_time_s",
            0.0,
            "s",
            "PID: derivative time T_d (0: no derivative)",
            0.0,
            10.0,
        ),
        P(
            "pid_model_feedforward",
            False,
            "",
            "PID: feed forward (tau dPd/dt + P)/Ps, the sliding mode's model terms, instead of "
            "Pd/Ps",
        ),
        P(
            "duty_map",
            "averaging",
            "",
            "u to duty: 'paper' (eq 13) or 'averaging' (exact)",
            choices=tuple(DUTY_MAPS),
        ),
        P(
            "pwm_frequency_hz",
            400.0,
            "Hz",
            "valve PWM frequency, for dead-time compensation",
            1.0,
            10000.0,
        ),
        P(
            "valve_open_delay_s",
            0.45e-3,
            "s",
            "controller's belief of the valve opening delay",
            0.0,
            0.05,
        ),
        P(
            "valve_close_delay_s",
            0.2e-3,
            "s",
            "controller's belief of the valve closing delay",
            0.0,
            0.05,
        ),
        P(
            "compensate_valve_delays",
            True,
            "",
            "lengthen non-zero duties by the net valve dead time",
        ),
        P("max_step_s", 0.01, "s", "longest dt integrated in one step (guards pauses)", 1e-4, 1.0),
        P(
            "publish_controller_state",
            False,
            "",
            "also publish the law's internals (u, u_eq, s) each step",
            read_only=True,
        ),
        P(
            "sensor_timeout_s",
            0.25,
            "s",
            "no pressure reading for this long (wall): valves to the safe state (input_sync "
            "exact: only reported; the simulator declares a silent muscle in lockstep)",
            1e-3,
            60.0,
        ),
        P(
            "safe_valve_state",
            "hold",
            "",
            "safe state: hold (both valves closed) or vent (exhaust open)",
            choices=SAFE_VALVE_STATES,
        ),
    ),
)


RECORDER = ParameterSchema(
    MODEL,
    (
        P(
            "bag_path",
            "",
            "",
            "rosbag2 folder to create (must not exist unless overwrite)",
            read_only=True,
        ),
        P("storage", "mcap", "", "storage plugin", choices=("mcap", "sqlite3"), read_only=True),
        P("overwrite", False, "", "replace an existing bag folder", read_only=True),
        P(
            "topics",
            "",
            "",
            "comma-separated topic names to record (empty: every topic of the graph)",
            read_only=True,
        ),
        P(
            "run_description",
            "{}",
            "",
            "JSON object stored in the bag's custom data",
            read_only=True,
        ),
        P(
            "wait_for_publishers",
            "",
            "",
            "comma-separated topics whose publishers must be matched before "
            "the recorder reports ready (the bringup starts the simulator after that)",
            read_only=True,
        ),
        P(
            "poll_period_s",
            0.01,
            "s",
            "take and write what arrived this often instead of waking on every message "
            "(the reader queues up to its depth, 5000 per topic, meanwhile; "
            "0: wake on every message)",
            0.0,
            0.5,
            read_only=True,
        ),
        P(
            "drain_idle_s",
            0.3,
            "s",
            "on stop, close after this long without a message",
            0.01,
            10.0,
            read_only=True,
        ),
        P(
            "drain_max_s",
            1.5,
            "s",
            "on stop, close after at most this long",
            0.01,
            60.0,
            read_only=True,
        ),
    ),
)


def joint_name_of(values: dict, namespace: str) -> str:
    """Return the joint_name parameter, or the namespace's last part if it is '' ('joint' at /)."""
    return values["joint_name"] or default_joint_name(namespace)


def geometry_from(values: dict) -> MuscleGeometry:
    return MuscleGeometry(
        values["braid_length_m"],
        values["braid_turns"],
        values["pulley_radius_m"],
        values["working_length_m"],
    )


def gains_from(values: dict) -> SlidingModeGains:
    return SlidingModeGains(
        values["supply_pressure_pa"],
        values["time_constant_s"],
        values["switching_gain"],
        values["smoothing_factor_per_pa"],
        values["integral_time_s"],
        values["max_step_s"],
        values["rate_feedforward"],
    )


def paper_gains_from(values: dict) -> PaperSlidingModeGains:
    return PaperSlidingModeGains(
        values["supply_pressure_pa"],
        values["time_constant_s"],
        values["switching_gain"],
        values["paper_smoothing_factor"],
        values["paper_pressure_unit_pa"],
        values["max_step_s"],
    )


def pid_gains_from(values: dict) -> PidGains:
    return PidGains(
        values["supply_pressure_pa"],
        values["pid_proportional_gain_per_pa"],
        values["pid_integral_time_s"],
        values["pid_derivative_time_s"],
        values["max_step_s"],
        values["pid_model_feedforward"],
        values["time_constant_s"],
    )


def force_loop_from(values: dict) -> MuscleForceLoop:
    """Return the muscle's force loop as the smc node's parameters configure it.

    The gains of its control_law (open_loop takes sliding mode's: its law is never run).
    """
    law = values["control_law"]
    if law == "pid":
        gains = pid_gains_from(values)
    elif law == "paper_sliding_mode":
        gains = paper_gains_from(values)
    else:
        gains = gains_from(values)
    return MuscleForceLoop(
        gains, geometry_from(values), values["duty_map"], valve_timing_from(values)
    )


def valve_timing_from(values: dict) -> ValveTimingModel:
    return ValveTimingModel(
        1.0 / values["pwm_frequency_hz"],
        values["valve_open_delay_s"],
        values["valve_close_delay_s"],
        values["compensate_valve_delays"],
    )

"""The reference tables of docs/, generated from the code that defines them.

The topic contract (docs/topics.md) and every node's parameters (docs/parameters.md).

    python -m pam_joint_control.tooling.reference_tables          # rewrite both files
    python -m pam_joint_control.tooling.reference_tables --check  # exit 1 if either is out of date
"""

from __future__ import annotations

import argparse
from pathlib import Path

from pam_joint_control.schema.node_parameters import ALLOCATOR, RECORDER, REFERENCE_GENERATOR, SMC
from pam_joint_msgs_py.topics import markdown_table
from pam_joint_sim.simulator_parameters import PLANT_SIMULATOR

DOCS = Path(__file__).resolve().parents[2] / "docs"
REGENERATE = "python -m pam_joint_control.tooling.reference_tables"
NODE_SCHEMAS = (
    ("reference_generator", REFERENCE_GENERATOR),
    ("allocator", ALLOCATOR),
    ("smc_1, smc_2 (executable smc)", SMC),
    ("plant_simulator", PLANT_SIMULATOR),
    ("recorder", RECORDER),
)


def _modes_of(profile) -> str:
    """Return who subscribes with ``profile``: the modes (qos.READER_OF_MODE) that pick it."""
    from pam_joint_msgs_py import qos
    modes = [f"`{mode}`" for mode, reader in qos.READER_OF_MODE.items() if reader is profile]
    return f"a node whose {' or '.join(qos.MODE_PARAMETERS)} is {' or '.join(modes)}"


def qos_table() -> str:
    """Return the QoS of each role (pam_joint_msgs_py/qos.py) as a markdown table."""
    # Imported here: qos.py needs rclpy, and this layer imports without ROS (test_layers).
    from pam_joint_msgs_py import qos
    rows = [
        ("publisher (every topic)", "every node", qos.CONTROL),
        (
            "subscription, lockstep",
            _modes_of(qos.LOCKSTEP_READER),
            qos.LOCKSTEP_READER,
        ),
        (
            "subscription, real time",
            _modes_of(qos.REALTIME_READER),
            qos.REALTIME_READER,
        ),
        (
            "subscription, external commands",
            "reference_generator (command/*, either mode: sparse, each one counts)",
            qos.CONTROL,
        ),
        ("subscription, no mode", "a node declaring neither (tools, benchmarks)", qos.CONTROL),
        ("subscription, recording", "recorder (every topic)", qos.RECORDING),
    ]
    lines = ["| role | who | QoS (all volatile) |", "|---|---|---|"]
    lines += [f"| {role} | {who} | {qos.describe(profile)} |" for role, who, profile in rows]
    return "\n".join(lines)


def topics_page() -> str:
    """docs/topics.md: every topic of one joint's namespace, and the QoS of each role."""
    from pam_joint_msgs_py import qos
    overridable = "|".join(qos.OVERRIDABLE)
    return (
        f"# Topics\n\nGenerated from `pam_joint_msgs_py/topics.py` and `pam_joint_msgs_py/qos.py` "
        f"by `{REGENERATE}`; do not edit.\n"
        f"Every name is relative: one namespace holds one joint.\n\n{markdown_table()}\n\n"
        f"## QoS per role\n\n"
        f"Reliable on every endpoint but a real-time node's subscriptions; the history depth is "
        f"each end's own (it is not part of QoS compatibility). A reliable keep-last writer drops "
        f"a sample for a reader more than its depth behind, so every writer keeps a deep history: "
        f"a recorder, or a lockstep node catching up after a stall, gets every sample in order. A "
        f"real-time node keeps only the newest sample of each input, best effort: when it falls "
        f"behind it acts on the newest data, not on a backlog, and a resent sample would be stale "
        f"(it also takes a driver's best-effort sensor-data QoS). `/clock` readers are rclpy's "
        f"own (use_sim_time: best effort, keep-last 1).\n\n"
        f"{qos_table()}\n\n"
        f"Every endpoint's QoS is overridable at start-up, per node, with the read-only "
        f"parameters `qos_overrides.<resolved topic>.<publisher|subscription>.<{overridable}>`, "
        f"e.g. `--ros-args -p qos_overrides./joint_states.subscription.depth:=50` (in a "
        f"namespace: `qos_overrides./left_elbow/joint_states...`). A publisher overridden to best "
        f"effort is never routed in process (a composed graph) and cannot serve reliable "
        f"readers. On a /joint_states that N joints share, a real-time reader that keeps one "
        f"message may find only another joint's: give its subscription a depth of N (the "
        f"bringup's --shared-joint-states does).\n"
    )


def parameters_page() -> str:
    """docs/parameters.md: every node's parameters.

    With type, default, bounds, unit and description.
    """
    sections = "\n".join(
        f"## {title}\n\n{schema.markdown_table()}\n" for title, schema in NODE_SCHEMAS
    )
    return (
        f"# Parameters\n\nGenerated from the schemas "
        f"(`pam_joint_control/schema/node_parameters.py`, "
        f"`pam_joint_sim/simulator_parameters.py`) by `{REGENERATE}`; do not edit. "
        f"Defaults are what a node declares; `config/pam_joint.yaml` sets the values "
        f"the graph runs on.\n\n{sections}"
    )


PAGES = {"topics.md": topics_page, "parameters.md": parameters_page}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check", action="store_true", help="only compare; exit 1 if a page is out of date"
    )
    arguments = parser.parse_args(argv)
    stale = []
    for name, page in PAGES.items():
        path, text = DOCS / name, page()
        if arguments.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(name)
        else:
            path.write_text(text)
            print(f"wrote {path}")
    for name in stale:
        print(f"docs/{name} is out of date: run {REGENERATE}")
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())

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


def topics_page() -> str:
    """docs/topics.md: every topic of one joint's namespace."""
    return (
        f"# Topics\n\nGenerated from `pam_joint_msgs_py/topics.py` by `{REGENERATE}`; "
        f"do not edit.\n"
        f"Every name is relative: one namespace holds one joint.\n\n{markdown_table()}\n"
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

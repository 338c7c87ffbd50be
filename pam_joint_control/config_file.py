"""Read a node's parameters from the package YAML the way rcl does, without ROS.

Sections apply in order ``/**``, ``/**/<node>``, ``<node>``, ``/<node>``,
later ones overriding earlier; keys a schema does not declare are skipped
(rcl ignores them too). The batch runner uses this so that it runs on
exactly the values the nodes would get.
"""
from __future__ import annotations

from pathlib import Path

from pam_joint_control.parameters import ParameterSchema


def load_sections(path) -> dict:
    from ruamel.yaml import YAML
    document = YAML(typ="safe").load(Path(path).read_text()) or {}
    return {key: (value or {}).get("ros__parameters", {}) or {} for key, value in document.items()}


def parameters_for(node_name: str, schema: ParameterSchema, path, overrides: dict | None = None) -> dict:
    """Resolved values for ``node_name``: schema defaults, then the YAML, then ``overrides``."""
    sections = load_sections(path)
    merged = {}
    for key in ("/**", f"/**/{node_name}", node_name, f"/{node_name}"):
        merged.update({k: v for k, v in sections.get(key, {}).items() if k in schema})
    merged.update(overrides or {})
    return schema.resolve(merged)

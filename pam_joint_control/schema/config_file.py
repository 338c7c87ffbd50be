"""Read a node's parameters from the package YAML the way rcl does, without ROS.

Sections apply in order ``/**``, ``/**/<node>``, ``<node>``, ``/<node>``,
later ones overriding earlier; keys a schema does not declare are skipped
(rcl ignores them too). The batch runner uses this so that it runs on
exactly the values the nodes would get.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from pam_joint_control.schema.parameters import ParameterSchema


def load_sections(path) -> dict:
    from ruamel.yaml import YAML

    document = YAML(typ="safe").load(Path(path).read_text()) or {}
    return {key: (value or {}).get("ros__parameters", {}) or {} for key, value in document.items()}


def parameters_for(
    node_name: str, schema: ParameterSchema, path, overrides: dict | None = None
) -> dict:
    """Return the resolved values for ``node_name``.

    Schema defaults, then the YAML, then ``overrides``.
    """
    sections = load_sections(path)
    merged = {}
    for key in ("/**", f"/**/{node_name}", node_name, f"/{node_name}"):
        merged.update({k: v for k, v in sections.get(key, {}).items() if k in schema})
    merged.update(overrides or {})
    return schema.resolve(merged)


PACKAGE = "pam_joint"


def find_config(name: str = "pam_joint.yaml") -> Path:
    """Return the package's config file.

    The source tree's, else the installed share/pam_joint/config.
    """
    source = Path(__file__).resolve().parents[2] / "config" / name
    if source.is_file():
        return source
    prefixes = [p for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p] + [
        sys.prefix
    ]
    for prefix in prefixes:
        installed = Path(prefix) / "share" / PACKAGE / "config" / name
        if installed.is_file():
            return installed
    raise FileNotFoundError(
        f"{name} found neither in the source tree nor in share/{PACKAGE}/config"
    )


@functools.cache
def default_config() -> Path:
    """Return the package's pam_joint.yaml, looked up on first use."""
    return find_config()

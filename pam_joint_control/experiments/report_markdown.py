"""The report's Markdown pieces: tables, numbers, saved figures."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.pyplot as plt

from pam_joint_control.analysis.report_figures import DPI


def table(headers, rows) -> str:
    """Return a Markdown table."""
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


def save(figure, path: Path) -> str:
    """Save and close ``figure``; return its file name (relative to the report)."""
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return path.name


def pct(value: float) -> str:
    """Return a percentage with two decimals, '-' for NaN."""
    return "-" if not math.isfinite(value) else f"{value:.2f} %"

"""make bench's publication: docs/performance/latest.md and one JSON per run, named by commit."""

import json

from pam_joint_control.bench.benchmarks import BENCH_ROWS, publish, source_commit


def test_publish_writes_the_table_with_machine_and_commit_and_keeps_every_run(tmp_path):
    figures = {
        "commit": "0123456789ab",
        "machine": {"cpus": 2, "python": "3.11.7", "platform": "linux", "time": "T"},
        "duration_s": 5.0,
        "repeats": 2,
        "batch_rtf": 412.5,
        "lockstep_rtf_composed": 11.7,
    }
    first = publish(figures, tmp_path)
    second = publish({**figures, "commit": "ba9876543210"}, tmp_path)
    assert first.name.endswith("-0123456789ab.json") and second.name.endswith("-ba9876543210.json")
    assert json.loads(first.read_text()) == figures
    assert len(list((tmp_path / "runs").glob("*.json"))) == 2
    page = (tmp_path / "latest.md").read_text()
    assert "commit `ba9876543210`" in page and "2 CPUs" in page
    assert "412.500" in page and "11.700" in page  # the figures, as format_bench prints them
    for key, *_ in BENCH_ROWS:
        assert key in page  # every row, measured or not ("-")


def test_the_commit_is_this_checkouts():
    commit = source_commit()
    assert commit == "unknown" or len(commit.removesuffix("-dirty")) == 12

"""recorder: writes the joint's topics to a rosbag2 folder (format version 9, mcap or sqlite3).

Messages are taken serialized (``raw=True``) and written as they came, with
the message definitions of ROS 2 Jazzy, so ``ros2 bag`` and other readers
decode them. The controller's model parameters and ``run_description`` go
into the bag's custom data ("pam_joint.run", JSON) so a bag explains itself.

On SIGINT/SIGTERM it keeps taking messages until none has come for
``drain_idle_s`` (at most ``drain_max_s``), then closes the bag and prints
one line with the count per topic.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import NoReturn

from rclpy.node import Node
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from pam_joint_control.core.health import WARN, Health
from pam_joint_control.ros.declared_parameters import (
    DeclaredParameters,
    InvalidStartupParameters,
)
from pam_joint_control.ros.diagnostics import DiagnosticsReporter
from pam_joint_control.ros.hot_loop import HotLoop
from pam_joint_control.ros.node_runtime import exit_process, run_node
from pam_joint_control.schema.node_parameters import MODEL, RECORDER
from pam_joint_msgs_py import qos
from pam_joint_msgs_py.topics import all_topics

RUN_DESCRIPTION_KEY = "pam_joint.run"


class Recorder(Node):
    """Every topic is served by a HotLoop (no executor task per message).

    Each message is written with the middleware's receive time as the bag timestamp.
    """

    def __init__(self, cli_args=None):
        super().__init__("recorder", cli_args=cli_args)
        self.params = DeclaredParameters(self, RECORDER)
        path = Path(self.params["bag_path"])
        if not self.params["bag_path"]:
            raise InvalidStartupParameters(
                self, ["bag_path='' is empty; allowed: the folder to write the bag to"]
            )
        if path.exists():
            if not self.params["overwrite"]:
                raise InvalidStartupParameters(
                    self,
                    [f"bag_path={str(path)!r} exists; allowed: a new folder, or overwrite:=true"],
                )
            shutil.rmtree(path)
        wanted = {name.strip() for name in self.params["topics"].split(",") if name.strip()}
        topics = [t for t in all_topics() if not wanted or t.name in wanted]
        storage = StoragePlugin.MCAP if self.params["storage"] == "mcap" else StoragePlugin.SQLITE3
        self.writer = Writer(path, version=9, storage_plugin=storage)
        description = json.loads(self.params["run_description"])
        description["model"] = {spec.name: self.params[spec.name] for spec in MODEL}
        description.setdefault("namespace", self.get_namespace())
        self.writer.set_custom_data(RUN_DESCRIPTION_KEY, json.dumps(description, sort_keys=True))
        self.writer.open()
        self.closed = False
        typestore = get_typestore(Stores.ROS2_JAZZY)
        self.hot = HotLoop(self, poll_period_s=self.params["poll_period_s"])
        self.counts = {}
        self.gaps = {}  # resolved name -> messages missing between sequence numbers
        self.last_sequence = {}
        self.mixed_sources = set()  # topics on which two publishers' sequences interleave
        self.relative_of = {}  # resolved name -> relative name
        self.recorded = {}  # relative name -> subscription
        for topic in topics:
            resolved = self.resolve_topic_name(topic.name)
            connection = self.writer.add_connection(resolved, topic.type_name, typestore=typestore)
            subscription = self.hot.subscribe(
                topic,
                self._writer_for(resolved, topic.name, connection),
                qos.RECORDING,
                raw=True,
                with_info=True,
            )
            self.counts[resolved] = 0
            self.gaps[resolved] = 0
            self.recorded[topic.name] = subscription
            self.relative_of[resolved] = topic.name
        awaited = [
            name.strip() for name in self.params["wait_for_publishers"].split(",") if name.strip()
        ]
        unknown = [name for name in awaited if name not in self.recorded]
        if unknown:
            raise ValueError(f"wait_for_publishers names topics not recorded: {unknown}")
        self.awaited = awaited
        # Said on /diagnostics (awaited_publishers_matched), where a supervisor such as the
        # bringup waits for it before it starts the run; and in the log.
        self.awaited_matched = not awaited
        self.hot.every(0.05, self._report_when_matched)
        self.hot.every(0.1, self._settle_mixed_topics)
        self.health = Health()
        self.diagnostics = DiagnosticsReporter(self, self.hot, self.health, self._refresh_health)
        self.get_logger().info(
            f"recording {len(topics)} topics to {path} ({self.params['storage']})"
        )

    def _refresh_health(self) -> None:
        lost = sum(self.gaps.values())
        self.health.counters.update(
            messages=sum(self.counts.values()),
            sequence_gaps=lost,
            bag=self.params["bag_path"],
            awaited_publishers_matched=self.awaited_matched,
        )
        if lost:
            self.health.set("gaps", WARN, f"{lost} messages missing between sequence numbers")

    def _report_when_matched(self) -> None:
        if self.awaited and all(
            self.recorded[name].get_publisher_count() > 0 for name in self.awaited
        ):
            self.get_logger().info(f"publishers matched on {len(self.awaited)} awaited topics")
            self.awaited = []
            self.awaited_matched = True
            self.diagnostics.publish()  # now, not at the next 1 Hz report: a run waits for it

    def _settle_mixed_topics(self) -> None:
        """Let a topic that two publishers shared, and has one again, count gaps afresh.

        Here, between takes (every queued message is in): a message of the departed publisher
        still queued would otherwise set the baseline, and the remaining one's next number would
        look like a jump over thousands.
        """
        for resolved in list(self.mixed_sources):
            if self.recorded[self.relative_of[resolved]].get_publisher_count() <= 1:
                self.mixed_sources.discard(resolved)
                self.last_sequence.pop(resolved, None)

    def _writer_for(self, topic_name: str, relative_name: str, connection):
        write, counts, gaps, last_sequence = (
            self.writer.write,
            self.counts,
            self.gaps,
            self.last_sequence,
        )
        recorded = self.recorded
        mixed = self.mixed_sources

        def record(data: bytes, info: dict) -> None:
            write(connection, info.get("received_timestamp") or time.time_ns(), data)
            counts[topic_name] += 1
            # A publisher's sequence numbers count up by one: with a single publisher (asked only
            # when the count jumps, which is rare), a jump is a message lost. A message does not
            # say whose it is: a number at or below the last is another publisher's (or a
            # restarted one's), and jumps are no losses until the topic has one publisher again
            # (_settle_mixed_topics).
            sequence, last = info.get("publication_sequence_number"), last_sequence.get(topic_name)
            if sequence is not None:
                if last is not None and topic_name not in mixed:
                    if sequence <= last:
                        mixed.add(topic_name)
                    elif (
                        sequence > last + 1
                        and recorded[relative_name].get_publisher_count() == 1
                    ):
                        gaps[topic_name] += sequence - last - 1
                last_sequence[topic_name] = sequence

        return record

    def run(self, executor, stop) -> int:
        self.hot.run(executor, stop)
        # Drain: keep taking until the topics have been quiet for drain_idle_s (at most
        # drain_max_s).
        started = time.monotonic()
        idle, longest = self.params["drain_idle_s"], self.params["drain_max_s"]
        quiet_since = started
        while time.monotonic() - quiet_since < idle and time.monotonic() - started < longest:
            if self.hot.take_all():
                quiet_since = time.monotonic()
            else:
                time.sleep(0.005)
        return 0

    def shutdown(self) -> None:
        if not self.closed:
            self.hot.take_all()
            self.writer.close()
            self.closed = True
            summary = ", ".join(
                f"{name}: {count}" + (f" ({self.gaps[name]} lost)" if self.gaps[name] else "")
                for name, count in self.counts.items()
            )
            print(
                f"recorder: closed {self.params['bag_path']} "
                f"({sum(self.counts.values())} messages, "
                f"{sum(self.gaps.values())} sequence gaps; {summary})",
                flush=True,
            )


def main(args=None) -> NoReturn:
    exit_process(run_node(Recorder, args))


if __name__ == "__main__":
    main()

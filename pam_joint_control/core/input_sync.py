"""When a control step may run, given the latest stamped message of each input.

Two rules, chosen by the clock, not by the node:

* exact (use_sim_time): a step runs for stamp t once every input holds a
  message stamped t. In lockstep the simulator stops the clock until the
  step's duties arrive, so waiting costs nothing and the run is
  deterministic. If the same complete set shows up again (the simulator
  re-sends a step whose duties it never got), the step is *repeated*: the
  node re-publishes its cached output without integrating twice. Each
  input keeps its last ``BACKLOG`` stamps, so a node that stalled while
  the simulator went on without it (lockstep timeouts) catches up on the
  steps it missed (up to ``BACKLOG`` of them), in order, instead of only
  the newest one.
* latest (wall clock): a step runs whenever the trigger input arrives,
  with the newest message of every other input, as on hardware. Inputs
  named ``same_instant`` come from the same sample as the trigger (the
  muscle's sensors beside the target the allocator made from that
  sample, stamped within ``same_instant_tolerance_ns`` of it): if the
  trigger overtakes theirs, the step waits for it, but never past the
  next trigger (that one then runs on what it has, the waiting one is
  dropped, and waiting stops until that input catches up).

A message older than the one already held is refused (counted by caller).
"""

from __future__ import annotations

from typing import NamedTuple

NEW, REPEAT, WAIT, OUT_OF_ORDER = "new", "repeat", "wait", "out_of_order"

# Stamps kept per input in exact mode. While a node every muscle waits on (the allocator) stalls,
# the simulator goes on by about one step a second (it waits lockstep_timeout_s twice per step), so
# 16 steps cover a stall of many seconds. A stalled smc holds up only its own muscle: the other
# keeps lockstep at full speed, and after the stall that smc catches up on the last 16 steps only
# (its valves were safe).
BACKLOG = 16


class SyncResult(NamedTuple):
    verdict: str
    stamp_ns: int = 0
    values: dict | None = None


_WAIT = SyncResult(WAIT)  # the commonest verdict, made once (an offer runs per input message)


class StampedInputs:
    def __init__(
        self, names, trigger: str, exact: bool, same_instant=(), same_instant_tolerance_ns: int = 0
    ):
        if trigger not in names:
            raise ValueError(f"trigger {trigger!r} not among inputs {names}")
        if trigger in same_instant or not set(same_instant) <= set(names):
            raise ValueError(f"same_instant {same_instant} must name other inputs of {names}")
        self.names = tuple(names)
        self.trigger = trigger
        self.exact = exact
        self.same_instant = tuple(same_instant)
        self.same_instant_tolerance_ns = same_instant_tolerance_ns
        self.latest = {name: None for name in self.names}
        self.recent = {
            name: {} for name in self.names
        }  # exact: stamp -> value, oldest first, at most BACKLOG
        self.last_step_ns = -1
        self.waiting_ns = (
            None  # wall clock: the trigger stamp a step waits on for its same-instant inputs
        )
        self.lagging = False  # a same-instant input fell a trigger behind: do not wait for it
        self.same_instant_waits = 0  # steps that waited for a same-instant input (diagnostics)
        self.same_instant_given_up = (
            0  # waits that the next trigger ended: that step ran without it
        )

    def mark_done(self, stamp_ns: int) -> None:
        """Record that a step for ``stamp_ns`` ran without this rule.

        A watchdog went on without an input.
        """
        self.last_step_ns = max(self.last_step_ns, stamp_ns)

    def pending(self):
        """(stamp_ns, value) of the trigger input if it is newer than the last step, else None."""
        held = self.latest[self.trigger]
        return held if held is not None and held[0] > self.last_step_ns else None

    def all_pending(self) -> list:
        """Every (stamp_ns, value) of the trigger input newer than the last step, oldest first.

        Exact mode: the backlog; on the wall clock only the newest counts.
        """
        if not self.exact:
            held = self.pending()
            return [] if held is None else [held]
        return [
            (stamp, value)
            for stamp, value in self.recent[self.trigger].items()
            if stamp > self.last_step_ns
        ]

    def offer(self, name: str, stamp_ns: int, value) -> SyncResult:
        held = self.latest[name]
        if held is not None and stamp_ns < held[0]:
            return SyncResult(OUT_OF_ORDER, stamp_ns)
        self.latest[name] = (stamp_ns, value)
        if self.exact:
            return self._offer_exact(name, stamp_ns, value)
        return self._offer_latest(name, stamp_ns)

    def _offer_latest(self, name: str, stamp_ns: int) -> SyncResult:
        """Return the step of the trigger's stamp on the newest of every input.

        Same-instant inputs are waited for.
        """
        if any(entry is None for entry in self.latest.values()):
            return _WAIT
        oldest_ok_ns = self.latest[self.trigger][0] - self.same_instant_tolerance_ns
        behind = [n for n in self.same_instant if self.latest[n][0] < oldest_ok_ns]
        if name == self.trigger:
            if behind and not self.lagging and self.waiting_ns is None:
                self.waiting_ns = stamp_ns
                self.same_instant_waits += 1
                return _WAIT
            if behind and self.waiting_ns is not None:
                self.lagging = True  # what it waited for never came before this trigger
                self.same_instant_given_up += 1
            self.waiting_ns = None
            step_ns = stamp_ns
        else:
            if not behind:
                self.lagging = False
            if self.waiting_ns is None or behind:
                return _WAIT
            step_ns, self.waiting_ns = self.waiting_ns, None
        self.last_step_ns = step_ns
        return SyncResult(NEW, step_ns, {key: entry[1] for key, entry in self.latest.items()})

    def _offer_exact(self, name: str, stamp_ns: int, value) -> SyncResult:
        """Return the step of ``stamp_ns`` once every input holds that stamp.

        The stamp is looked for among each input's recent ones.
        """
        recent = self.recent[name]
        recent[stamp_ns] = value  # a re-send replaces its own entry
        if len(recent) > BACKLOG:
            del recent[next(iter(recent))]
        values = {}
        for other, held in self.recent.items():
            if stamp_ns not in held:
                return _WAIT
            values[other] = held[stamp_ns]
        if stamp_ns == self.last_step_ns:
            return SyncResult(REPEAT, stamp_ns)
        if stamp_ns < self.last_step_ns:
            # A step already run: the node went on without this late input (and counted that); a
            # later step must not run twice, nor an earlier one after it.
            return _WAIT
        self.last_step_ns = stamp_ns
        return SyncResult(NEW, stamp_ns, values)

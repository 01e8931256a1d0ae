"""A cycle's result, assembled in one place from the cycle's own events.

``CycleResults`` listens to the event log. A ``cycle`` event (started) opens a summary for its instruction;
the ``attempt`` events and the end of each ``stage`` event of that instruction fill it in: wall time per
stage, the correction's outcome for each candidate, the latest raw and corrected grasps, the latest failure.
``ReportResult`` (and the runner, when a cycle ends without reaching it) turns the summary into the one
``result`` event. No leaf edits a shared record: what a leaf wants in the result, it says in its events.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from executive.errors import CycleReason
from executive.instructions import Instruction
from perception.types import Grasp2D


@dataclass
class CycleSummary:
    """What one cycle's events said so far."""

    instruction_id: int
    started: float  # robot clock, s
    attempts: int = 0
    timings_ms: dict[str, float] = field(default_factory=dict)  # stage name -> wall ms, summed over retries
    corrections: list[str] = field(default_factory=list)  # the correction's outcome for each candidate given it
    raw_grasp: dict | None = None  # events.grasp_record of the latest candidate, as the network gave it (lifted)
    corrected_grasp: dict | None = None  # ... of the latest corrected grasp (None when the raw one was used)
    failure: tuple[str, str] | None = None  # (reason, message) of the latest stage that failed
    perceived: bool = False  # a Perceive succeeded in this cycle (its frame is this cycle's)
    targeted: bool = False  # a SelectTarget succeeded in this cycle (its mask is this cycle's)


def grasp_from_record(record: dict | None) -> Grasp2D | None:
    """The pixel grasp of an events.grasp_record (for drawing the cycle's image)."""
    if record is None:
        return None
    pixels = record["pixels"]
    return Grasp2D((pixels["u"], pixels["v"]), pixels["angle"], pixels["width"], pixels["quality"])


class CycleResults:
    """An event-log listener holding the summary of the cycle that runs now (``current``)."""

    def __init__(self) -> None:
        self.current: CycleSummary | None = None

    def __call__(self, event: dict) -> None:
        kind = event["event"]
        if kind == "cycle" and event.get("status") == "started":
            self.current = CycleSummary(event["id"], event["t"])
            return
        summary = self.current
        if summary is None or event.get("id") != summary.instruction_id:
            return
        if kind == "attempt":
            summary.attempts = event["attempt"]
        elif kind == "stage" and event["status"] != "running":
            stage = event["stage"]
            summary.timings_ms[stage] = summary.timings_ms.get(stage, 0.0) + event["duration_ms"]
            if "correction" in event:
                summary.corrections.append(event["correction"])
            if "raw_grasp" in event:
                summary.raw_grasp = event["raw_grasp"]
            if "corrected_grasp" in event:
                summary.corrected_grasp = event["corrected_grasp"]
            if event["status"] == "failure":
                summary.failure = (event["reason"], event.get("message", ""))
            elif event["status"] == "success":
                summary.perceived |= event["kind"] == "perceive"
                summary.targeted |= event["kind"] == "select_target"

    def summary_of(self, instruction_id: int) -> CycleSummary | None:
        summary = self.current
        return summary if summary is not None and summary.instruction_id == instruction_id else None

    def result(self, instruction: Instruction, success: bool, now: float, failure: tuple[str, str] | None = None) -> dict:
        """The fields of the instruction's ``result`` event, and the cycle closed.

        ``failure`` (reason, message) overrides what the events say: a withdrawn instruction, or a cycle
        that ended by a bug rather than a failed stage.
        """
        summary = self.summary_of(instruction.id)
        fields: dict = {"id": instruction.id, "success": success, "reason": "", "instruction": instruction.describe()}
        if not success:
            reason, message = failure or (summary.failure if summary is not None and summary.failure else
                                          (CycleReason.FAILED, "the cycle failed without a stage naming why"))
            fields.update(reason=reason, message=message)
        if summary is None:
            fields["attempts"] = 0
            return fields
        fields.update(
            attempts=summary.attempts,
            raw_grasp=summary.raw_grasp,
            corrected_grasp=summary.corrected_grasp,
            corrections=list(summary.corrections),
            timings_ms={stage: round(ms, 3) for stage, ms in summary.timings_ms.items()},
            robot_s=round(now - summary.started, 4),
        )
        self.current = None
        return fields

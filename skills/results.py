"""What a skill reports: a status value and a message (expected failures are values, not exceptions).

Misuse (a malformed argument) still raises; an outcome the cell must react to (the shoe is out of
reach, the arm refused the motion, the operator cancelled) is a :class:`SkillResult`.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class SkillStatus(StrEnum):
    SUCCESS = "success"
    PRECONDITION_FAILURE = "precondition_failure"
    PLANNING_FAILURE = "planning_failure"
    EXECUTION_FAILURE = "execution_failure"
    POSTCONDITION_FAILURE = "postcondition_failure"
    NO_CONTACT = "no_contact"
    """The plan ran to its end, but a motion meant to push the shoe felt no force: it touched nothing."""
    CANCELED = "canceled"


@dataclass(frozen=True)
class SkillResult:
    """Outcome of planning or running a skill; ``robot_time_s``: arm time the plan took (or would take)."""

    status: SkillStatus
    message: str = ""
    robot_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status is SkillStatus.SUCCESS


class SkillPlanningError(Exception):
    """A planner refused: the status says if the world was wrong (precondition) or no motion was found."""

    def __init__(self, status: SkillStatus, message: str) -> None:
        if status not in (SkillStatus.PRECONDITION_FAILURE, SkillStatus.PLANNING_FAILURE):
            raise ValueError(f"a planning error is a precondition or planning failure, not {status}")
        super().__init__(message)
        self.status = status
        self.message = message

    def __reduce__(self) -> tuple[type[SkillPlanningError], tuple[SkillStatus, str]]:
        return type(self), (self.status, self.message)  # survives a worker process's pickling

    def as_result(self) -> SkillResult:
        return SkillResult(self.status, self.message)


def precondition(message: str) -> SkillPlanningError:
    """Shorthand for a refusal because the perceived world does not allow the skill."""
    return SkillPlanningError(SkillStatus.PRECONDITION_FAILURE, message)


def planning(message: str) -> SkillPlanningError:
    """Shorthand for a refusal because no valid motion was found."""
    return SkillPlanningError(SkillStatus.PLANNING_FAILURE, message)


class MotionInterrupted(Exception):
    """A motion outside the tree (the home move) was cancelled and the arm halted: the cell must stop moving.

    The text is the reason (an operator's hold or stop, a fault).
    """

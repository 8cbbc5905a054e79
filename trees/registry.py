"""The explicit registry of what a tree file may name: node types (leaves, composites, decorators)
and Python subtree factories.

Nothing registers itself on import: :func:`default_registry` lists every entry here, so a reader
finds all of them in one place. Each node type declares its arguments (type, required, default)
so the loader can reject a file before anything is built. The ``skill`` leaf takes exactly the
names of the skill registry (:data:`skills.registry.SKILLS`): a skill added there is accepted by
the loader with no change here.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import py_trees

from behaviours.actions import Assess, GiveUp, ReportFailure, SkillAction
from behaviours.conditions import Condition, check_names
from behaviours.guards import GUARD_CHECKS, create_safety_guard_subtree
from behaviours.perceive import Perceive
from skills.registry import GO_HOME, SKILLS

Behaviour = py_trees.behaviour.Behaviour
Category = Literal["leaf", "composite", "decorator"]


@dataclass(frozen=True)
class ArgSpec:
    """One argument: ``kind`` is bool/int/float/str/list (of ``choices``), or str restricted to ``choices``."""

    kind: type
    required: bool = True
    default: Any = None
    choices: tuple[str, ...] = ()
    doc: str = ""

    def check(self, value: Any) -> str | None:
        """Why ``value`` does not fit (None when it does)."""
        if self.kind is list:
            if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
                return f"expected a list of names, got {value!r}"
            bad = [v for v in value if self.choices and v not in self.choices]
            return f"unknown {', '.join(bad)} (known: {', '.join(self.choices)})" if bad else None
        if self.kind is bool:
            ok = isinstance(value, bool)
        elif self.kind is int:
            ok = isinstance(value, int) and not isinstance(value, bool)
        elif self.kind is float:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        else:
            ok = isinstance(value, self.kind)
        if not ok:
            return f"expected {self.kind.__name__}, got {type(value).__name__} {value!r}"
        if self.choices and value not in self.choices:
            return f"unknown {value!r} (known: {', '.join(self.choices)})"
        return None


NAME = ArgSpec(str, doc="the node's name as shown in renderings")
MEMORY = ArgSpec(bool, doc="resume the running child (true) or re-check earlier children every tick (false)")


@dataclass(frozen=True)
class NodeType:
    """A node kind a tree file may use: how to build it and which arguments it takes."""

    name: str
    category: Category
    build: Callable[..., Behaviour]
    args: Mapping[str, ArgSpec]
    doc: str


@dataclass(frozen=True)
class SubtreeFactory:
    """A subtree written in Python (``create_<what>_subtree``), referenced by name from tree files."""

    name: str
    build: Callable[[], Behaviour]
    doc: str
    skills: tuple[str, ...] = ()
    """The skills (skills.registry names) its skill leaves run, so a tree that uses it is known to use them."""


@dataclass(frozen=True)
class Registry:
    node_types: Mapping[str, NodeType] = field(default_factory=dict)
    subtrees: Mapping[str, SubtreeFactory] = field(default_factory=dict)


def create_give_up_safely_subtree() -> Behaviour:
    """Send the arm home (even if that fails, still report), then fail with the recorded reason."""
    home = py_trees.decorators.FailureIsSuccess(
        name="Home even if it fails", child=SkillAction(name="Go home", skill=GO_HOME))
    return py_trees.composites.Sequence(name="Give up safely", memory=True,
                                        children=[home, ReportFailure(name="Report failure")])


def _composite(cls: type) -> Callable[..., Behaviour]:
    def build(*, name: str, memory: bool, children: list[Behaviour]) -> Behaviour:
        return cls(name=name, memory=memory, children=children)  # type: ignore[no-any-return]
    return build


def _forever(*, name: str, child: Behaviour) -> Behaviour:
    return py_trees.decorators.Repeat(name=name, child=child, num_success=-1)


def default_registry() -> Registry:
    """Every node type and Python subtree the packing trees use."""
    types = [
        NodeType("sequence", "composite", _composite(py_trees.composites.Sequence),
                 {"name": NAME, "memory": MEMORY}, "children in order until one does not succeed"),
        NodeType("selector", "composite", _composite(py_trees.composites.Selector),
                 {"name": NAME, "memory": MEMORY}, "children in priority order until one does not fail"),
        NodeType("repeat", "decorator", _forever, {"name": NAME},
                 "re-run the child after every success; ends only when the child fails"),
        NodeType("failure_is_success", "decorator", py_trees.decorators.FailureIsSuccess, {"name": NAME},
                 "turn the child's FAILURE into SUCCESS"),
        NodeType("inverter", "decorator", py_trees.decorators.Inverter, {"name": NAME},
                 "swap the child's SUCCESS and FAILURE"),
        NodeType("guard", "decorator", create_safety_guard_subtree,
                 {"name": NAME, "checks": ArgSpec(list, choices=GUARD_CHECKS, doc="safety checks, every tick")},
                 "eternal guard: halt the child within one tick when a check fails"),
        NodeType("perceive", "leaf", Perceive,
                 {"name": NAME, "timeout_s": ArgSpec(float, required=False, default=10.0,
                                                     doc="longest a capture+perception may take")},
                 "capture a frame, perceive, write the world model"),
        NodeType("assess", "leaf", Assess, {"name": NAME}, "judge the last step against the new perception"),
        NodeType("condition", "leaf", Condition,
                 {"name": NAME, "check": ArgSpec(str, choices=check_names(), doc="the check to evaluate")},
                 "SUCCESS when the named check holds"),
        NodeType("skill", "leaf", SkillAction,
                 {"name": NAME, "skill": ArgSpec(str, choices=tuple(SKILLS),
                                                 doc="a skill of skills/registry.py")},
                 "plan and run one skill on the shoe the planner picks"),
        NodeType("give_up", "leaf", GiveUp, {"name": NAME}, "record why no step applies"),
        NodeType("report_failure", "leaf", ReportFailure, {"name": NAME}, "end with FAILURE and the reason"),
    ]
    subtrees = [SubtreeFactory("give_up_safely", create_give_up_safely_subtree,
                               create_give_up_safely_subtree.__doc__ or "", skills=(GO_HOME,))]
    return Registry({t.name: t for t in types}, {s.name: s for s in subtrees})

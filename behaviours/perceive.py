"""The ``Perceive`` leaf: capture a frame, run perception, put the world model on the blackboard.

Capture and perception take tens to hundreds of milliseconds, so they run on a worker thread that
``initialise`` starts; ``update`` only looks whether it finished. A perception that raises is not
hidden: it becomes a :class:`Perception` whose ``problems`` name the error, and the closed loop
counts it against the pair's perception-failure limit.
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING, Any, Protocol

import py_trees
from py_trees.common import Access, Status

from behaviours import world_model as wm
from domain.perceived import Perception
from hal.messages import RgbdFrame
from perception.belief import PairBelief

if TYPE_CHECKING:
    from perception.prior import ShoePrior


class PerceptionSource(Protocol):
    """Anything that produces one perception of the scene now (blocking; runs on a worker thread)."""

    def perceive(self) -> Perception: ...


class FrameReader(Protocol):
    """Where frames come from: a camera (hal.interfaces.Camera) or a wrapper of one (a recorder's tee)."""

    def read(self, timeout: float | None = None) -> RgbdFrame: ...


class FramePerceiver(Protocol):
    """What turns one RGB-D frame into a perception (perception.pipeline.Perceiver)."""

    def perceive(self, frame: RgbdFrame) -> Perception: ...


def expect_pair(source: object, prior: ShoePrior | None) -> None:
    """Tell a perception source, or a perceiver, that a pair of the ``prior``'s type starts, if it can use that.

    The camera's perceiver then perceives with the type's catalogue prior and the pair's footprints
    (perception.prior, perception.split); the oracle has no use for either. A wrapper of a source or
    a perceiver (a recorder's, a timer's) passes it on with this, so that observing a run never
    changes what it perceives.
    """
    start = getattr(source, "expect_pair", None)
    if callable(start):
        start(prior)


class CameraPerception:
    """Camera + perceiver as a :class:`PerceptionSource`: one ``camera.read``, ``perceiver.perceive``, and
    the pair's tracked belief (perception.belief: which shoe is the left one, over the pair's frames)."""

    def __init__(self, camera: FrameReader, perceiver: FramePerceiver, read_timeout_s: float = 5.0) -> None:
        self.camera = camera
        self.perceiver = perceiver
        self.read_timeout_s = read_timeout_s
        self.belief = PairBelief()

    def perceive(self) -> Perception:
        frame = self.camera.read(timeout=self.read_timeout_s)
        return self.belief.update(self.perceiver.perceive(frame))

    def expect_pair(self, prior: ShoePrior | None) -> None:
        """A pair starts: the perceiver learns its type, the belief forgets the last pair's shoes."""
        self.belief.reset()
        expect_pair(self.perceiver, prior)


class Perceive(py_trees.behaviour.Behaviour):
    """Perceive the scene once per activation; SUCCESS when the world model is on the blackboard."""

    def __init__(self, name: str, timeout_s: float = 10.0) -> None:
        super().__init__(name=name)
        self.timeout_s = timeout_s
        self.blackboard = self.attach_blackboard_client(name=name)
        self.blackboard.register_key(key=wm.PERCEPTION_SOURCE, access=Access.READ)
        self.blackboard.register_key(key=wm.PERCEPTION, access=Access.WRITE)
        self._pool: ThreadPoolExecutor | None = None
        self._future: Future[Perception] | None = None
        self._started = 0.0

    def setup(self, **kwargs: Any) -> None:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="perceive")

    def initialise(self) -> None:
        if self._pool is None:
            raise RuntimeError(f"{self.name}: setup() was not called before the first tick")
        source: PerceptionSource = self.blackboard.get(wm.PERCEPTION_SOURCE)
        self._future = self._pool.submit(source.perceive)
        self._started = time.monotonic()
        self.feedback_message = "perceiving"

    def update(self) -> Status:
        future = self._future
        if future is None:
            return Status.FAILURE
        if not future.done() and time.monotonic() - self._started <= self.timeout_s:
            return Status.RUNNING
        self._future = None
        if not future.done():
            future.cancel()
            result = Perception(problems=(f"perception took longer than {self.timeout_s} s",))
        elif (exc := future.exception()) is not None:
            result = Perception(problems=(f"perception raised {type(exc).__name__}: {exc}",))
        else:
            result = future.result()
        self.blackboard.set(wm.PERCEPTION, result, overwrite=True)
        self.feedback_message = ("; ".join(result.problems) if result.problems else
                                 f"{len(result.shoes)} on the table, {len(result.shoes_in_box)} in the box")
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self._future is not None:
            self._future.cancel()  # a capture already under way finishes on the worker; its result is dropped
            self._future = None

    def shutdown(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

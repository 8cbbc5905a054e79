"""What ``cell run`` attaches to a station so its pairs are observed: recorders, the live view, and where they wrote.

``--record DIR`` (pictures and a replay per pair, cell/tools/record.py), ``--record FILE.mcap`` and
``--foxglove HOST:PORT`` (cell/tools/mcap_recorder.py) become members of one
:class:`cell.runtime.observers.Observers`; a run under an operator's control always has one, which
its HMI telemetry joins. :func:`attach_observers` then routes every perception, with the camera
frame it read, to them, and lets the Foxglove ones sample the arm.
"""

from __future__ import annotations

from typing import IO, TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cell.runtime.observers import Observers, PairObserver

if TYPE_CHECKING:
    from cell.station import DirectStation, ZenohStation


def open_observers(record: str | None, foxglove: str | None, *, controlled: bool,
                   out: IO[str]) -> Observers | None:
    """The observers ``--record`` and ``--foxglove`` ask for; None when nothing observes the pairs.

    Raises what opening them raises (a file that exists, a port taken, a non-loopback address),
    after closing those already opened.
    """
    members: list[PairObserver] = []
    try:
        if record is not None and record.endswith(".mcap"):
            from cell.tools.mcap_recorder import McapRecorder

            members.append(McapRecorder.open(record))
        elif record is not None:
            from cell.tools.record import Recorder

            members.append(Recorder(record))
        if foxglove is not None:
            from cell.tools.mcap_recorder import LiveView

            live = LiveView.serve(foxglove)
            members.append(live)
            print(f"cell run: Foxglove live view on {live.url} (open a Foxglove WebSocket connection there)",
                  file=out, flush=True)
    except BaseException:  # a recorder opened before the one that failed releases its file or port
        for member in members:
            member.close()
        raise
    return Observers(members) if members or controlled else None


def attach_observers(station: DirectStation | ZenohStation, observers: Observers, world_T_camera: NDArray[np.float64],
                     info: dict[str, Any]) -> None:
    """Route every perception of ``station``, with its frame, to ``observers``; the Foxglove ones follow the arm.

    With camera perception the frame is the one perceived (a tee on its camera); with the oracle one
    extra frame is captured per perception for the picture. ValueError when the station has no camera.
    """
    from behaviours.perceive import CameraPerception, FrameReader
    from cell.tools.mcap_recorder import FoxgloveObserver
    from cell.tools.record import FrameTee, RecordingPerception

    camera: FrameReader | None = station.camera
    if isinstance(station.perception, CameraPerception):
        tee = FrameTee(station.perception.camera)
        station.perception.camera = tee
        camera = tee
    if camera is None:
        raise ValueError("recording draws on the camera's frames, and this station has no camera")
    station.perception = RecordingPerception(station.perception, camera, observers, world_T_camera)
    for member in observers.members:
        if isinstance(member, FoxgloveObserver):  # the runtime hands observers no arm states: they sample it
            member.follow_arm(station.arm, world_T_camera, info)


def print_written(observers: Observers, pairs: int, out: IO[str]) -> None:
    """Where each recorder wrote, on the run's last lines."""
    for member in observers.members:
        if (where := member.written(pairs)) is not None:
            print(f"cell run: {where}", file=out, flush=True)

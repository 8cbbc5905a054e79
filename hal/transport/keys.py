"""The key expressions of one cell (DESIGN.md contract), all under ``shoepack/<cell_id>``."""

from __future__ import annotations

import re
from dataclasses import dataclass

ARM = "arm"
GRIPPER = "gripper"
CAMERA = "camera"
DEVICES: tuple[str, ...] = (ARM, GRIPPER, CAMERA)

_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")

EVERY_CELL = "shoepack/*"
"""The prefix of every cell on a session (a line of cells behind a router): ``shoepack/*/cell/state``."""


def cell_id_of(key: str) -> str | None:
    """The cell id in a key under ``shoepack/<cell_id>/...`` (None for any other key)."""
    parts = key.split("/")
    return parts[1] if len(parts) > 2 and parts[0] == "shoepack" and _NAME.match(parts[1]) else None


@dataclass(frozen=True)
class KeySpace:
    """Every key of a cell. ``cell_id`` is one key chunk: letters, digits, ``_`` and ``-``."""

    cell_id: str = "cell0"

    def __post_init__(self) -> None:
        if not isinstance(self.cell_id, str) or not _NAME.match(self.cell_id):
            raise ValueError(f"cell_id {self.cell_id!r}: use letters, digits, '_' or '-' only "
                             "(no '/', wildcards or spaces)")

    @property
    def prefix(self) -> str:
        return f"shoepack/{self.cell_id}"

    @property
    def arm_state(self) -> str:
        """Published at the state rate: ``shoepack.arm_state/1``."""
        return f"{self.prefix}/arm/state"

    @property
    def arm_execute(self) -> str:
        """Queryable: ``shoepack.joint_trajectory/1`` in, reply when the motion ends."""
        return f"{self.prefix}/arm/execute"

    @property
    def arm_stop(self) -> str:
        """Queryable (acknowledged) and subscriber (fire-and-forget put): stop the motion."""
        return f"{self.prefix}/arm/stop"

    @property
    def arm_reset(self) -> str:
        """Queryable: clear a protective or emergency stop where the arm allows it; reply ok or the reason not."""
        return f"{self.prefix}/arm/reset"

    @property
    def arm_heartbeat(self) -> str:
        """Subscriber on the arm side: the controller's ``shoepack.heartbeat/1``, fed to the arm's watchdog."""
        return f"{self.prefix}/arm/heartbeat"

    @property
    def gripper_state(self) -> str:
        return f"{self.prefix}/gripper/state"

    @property
    def gripper_command(self) -> str:
        return f"{self.prefix}/gripper/command"

    @property
    def camera_info(self) -> str:
        return f"{self.prefix}/camera/info"

    @property
    def camera_capture(self) -> str:
        return f"{self.prefix}/camera/capture"

    @property
    def cell_state(self) -> str:
        return f"{self.prefix}/cell/state"

    @property
    def cell_command(self) -> str:
        return f"{self.prefix}/cell/command"

    @property
    def cell_order(self) -> str:
        """Queryable: the next order's packing tree (``shoepack.cell_order/1``), taken in Idle only."""
        return f"{self.prefix}/cell/order"

    @property
    def cell_tree(self) -> str:
        """Published (and queryable, the latest): the packing tree's live status, ``shoepack.tree_status/1``."""
        return f"{self.prefix}/cell/tree"

    @property
    def cell_perception(self) -> str:
        """Published (and queryable, the latest): the last perception drawn on its camera frame, JPEG bytes
        with the ``shoepack.perception_overlay/1`` header as the attachment."""
        return f"{self.prefix}/cell/perception"

    @property
    def cell_pair(self) -> str:
        """Published (and queryable, the latest): the current pair's steps, ``shoepack.pair_progress/1``."""
        return f"{self.prefix}/cell/pair"

    @property
    def cell_figures(self) -> str:
        """Published (and queryable, the latest): production figures of this run, ``shoepack.cell_figures/1``."""
        return f"{self.prefix}/cell/figures"

    def alive(self, device: str) -> str:
        """Liveliness token of a device (``arm``, ``gripper``, ``camera``, or another single chunk)."""
        if not isinstance(device, str) or not _NAME.match(device):
            raise ValueError(f"device {device!r}: use letters, digits, '_' or '-' only")
        return f"{self.prefix}/alive/{device}"

"""What a shoe type looks like to the simulated camera: the ``appearance:`` mapping of its shoe file.

Why it is catalogue data: a new shoe type must be drawn as itself, not as whichever type the renderer
happened to know, and the shipped KeypointNet learnt the inside/outside and state cues from exactly these
values. Every field is named for what it draws; none names a shoe type. The loader
(:func:`domain.catalogue.load_shoe`) validates the mapping; docs/simulator.md lists every key.
"""

from __future__ import annotations

from dataclasses import dataclass

Rgb = tuple[float, float, float]

TOES = ("round", "pointed")
"""``round``: the outline's full width runs to a rounded toe; ``pointed``: a 10 % narrower outline whose
front quarter tapers to a point (a pump's)."""
HEELS = ("flat", "raised")
"""``flat``: the sole line lies on the table but under the arch; ``raised``: it climbs from the forefoot
to a heel seat at 55 % of the height and the upper's contour follows (a pump's)."""


@dataclass(frozen=True)
class ShoeAppearance:
    """Colours and drawn shapes of one shoe type (fractions are of the shoe's length L, width W, height H).

    Exactly one of ``collar_opening`` (a closed upper with a collar) and ``straps`` (an open upper held by
    straps, its footbed visible) is set; the loader enforces it.
    """

    upper: Rgb
    sole: Rgb
    lining: Rgb
    toe: str
    heel: str
    heel_post: bool
    """A stiletto post under the heel seat, drawn on both side profiles."""
    sole_band: float
    """Height of the sole band on the side profiles, fraction of H."""
    tread: bool
    """Tread bars across the sole (seen in the bottom state)."""
    collar_opening: tuple[float, float, float] | None
    """Centre along heel->toe, half length (of L), half width (of W) of the collar opening."""
    laces: bool
    straps: tuple[float, ...]
    """Where the straps of an open upper start, fractions of L from the heel (each 6 % of L wide)."""
    inside_arch_rise: float
    """How far (of H) the inside (medial) sole line rises under the arch; > 0 also cuts the arch out of the
    inside flank seen from above. With ``heel: raised`` the inside profile rises by 0.03 + this."""
    inside_shade: float
    """Brightness of the inside face relative to the outside one (1 = no shade cue)."""
    outside_mark: Rgb | None
    """Colour of the outside (lateral) mark: logo stripe, trim or buckle; None = a plain outside face."""

    @property
    def pointed_toe(self) -> bool:
        return self.toe == "pointed"

    @property
    def raised_heel(self) -> bool:
        return self.heel == "raised"

    @property
    def open_upper(self) -> bool:
        """An open upper held by straps (no collar): the top view shows the footbed between the straps."""
        return bool(self.straps)

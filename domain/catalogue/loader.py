"""Load and validate shoe and box type files, and the catalogue's index.

A shoe or box type is one YAML file under ``shoes/`` or ``boxes/`` beside this module (or any path
given explicitly): its physics, its appearance (what the simulated camera draws) and its nominal size
(what synthetic training scenes draw). ``catalogue.yaml`` names the type commands use when none is
given; the paper's types (what the bench measures) are those of the paper's tables
(domain/paper_tables.json). So no code names a type. Every key is documented in
docs/simulator.md. Loading validates everything and raises :class:`CatalogueError` naming the file,
the key and the problem, so a typo in a new type's file is found when it is loaded, not as strange
physics or a wrongly drawn shoe later.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from domain.catalogue.appearance import HEELS, TOES, Rgb, ShoeAppearance
from domain.scene import ShoeSize, ShoeState

CATALOGUE_DIR = Path(__file__).resolve().parent
INDEX_FILE = CATALOGUE_DIR / "catalogue.yaml"
NOMINAL_LENGTH_TOLERANCE = 0.02
"""How far (fraction) ``nominal_size_mm``'s length may be from ``length_mm``: synthetic scenes scale the
nominal size, and a nominal length off the modelled shoe's would train perception on another shoe."""
STATES = tuple(str(s) for s in ShoeState)

Polygon = tuple[tuple[float, float], ...]


class CatalogueError(ValueError):
    """A catalogue file is missing, unreadable or invalid; the message names file, key and problem."""

    def __init__(self, file: Path | str, key: str, problem: str) -> None:
        super().__init__(f"{file}: key '{key}': {problem}")
        self.file = str(file)
        self.key = key
        self.problem = problem

    def __reduce__(self) -> tuple[type[CatalogueError], tuple[str, str, str]]:
        return type(self), (self.file, self.key, self.problem)  # survives a worker process's pickling


@dataclass(frozen=True)
class MaterialSpread:
    """A physical parameter with its trial-to-trial spread: mean and standard deviation, clipped to [lo, hi]."""

    mean: float
    sd: float
    lo: float
    hi: float

    def sample(self, rng: np.random.Generator) -> float:
        return float(np.clip(rng.normal(self.mean, self.sd), self.lo, self.hi)) if self.sd > 0 else self.mean


@dataclass(frozen=True)
class ShoeModel:
    """The simulator's physical model of one shoe type (lengths in m, mass in kg, section in shoe (y, z)).

    The cross-section is the shoe's silhouette seen along its heel-toe axis, split into a sole and an
    upper made of convex polygons. The centre of mass follows from the polygons and
    ``sole_mass_fraction`` (the sole is denser than the upper).
    """

    name: str
    file: str
    length: float
    mass: float
    default_box: str
    """A catalogue box name, or the path of a box file (the shoe file's ``default_box`` resolved
    against the shoe file's folder)."""
    stable_states: frozenset[str]
    sole: tuple[Polygon, ...]
    upper: tuple[Polygon, ...]
    sole_mass_fraction: float
    corner_radius: float
    sole_friction: MaterialSpread
    sole_elasticity: MaterialSpread
    upper_friction: MaterialSpread
    upper_elasticity: MaterialSpread
    upper_compliance: MaterialSpread
    contact_offset: float
    placement_error: float
    appearance: ShoeAppearance
    """What the simulated camera draws (the file's ``appearance:``)."""
    nominal_size: ShoeSize
    """Length, width and height (m) synthetic training scenes draw the type at (the file's
    ``nominal_size_mm``): the whole shoe's envelope, collar and heel counter included, which the
    section's extents (:attr:`size`, the silhouette that acts in roll) leave out."""
    description: str = ""
    mid_height_fraction: float = 0.75
    """Height (along Z) of the section at mid-length as a fraction of the envelope's: where the other
    shoe of a pair lying antiparallel beside it (heel by toe) touches it."""

    @cached_property
    def outline(self) -> tuple[tuple[float, float], ...]:
        """Convex hull of the whole section (y, z), counter-clockwise."""
        points = np.array([p for poly in self.sole + self.upper for p in poly])
        return tuple((float(a), float(b)) for a, b in _convex_hull(points))

    @cached_property
    def com(self) -> tuple[float, float]:
        """Centre of mass (y, z) in shoe coordinates, m."""
        sole_c, _ = _union_centroid(self.sole)
        upper_c, upper_a = _union_centroid(self.upper)
        f = self.sole_mass_fraction
        c = f * sole_c + (1.0 - f) * upper_c if upper_a > 0 else sole_c
        return float(c[0]), float(c[1])

    @cached_property
    def size(self) -> ShoeSize:
        """Length along X, width across Y and height along Z in the top state (section extents)."""
        hull = np.array(self.outline)
        return ShoeSize(self.length, float(np.ptp(hull[:, 0])), float(np.ptp(hull[:, 1])))

    @property
    def width(self) -> float:
        return self.size.width

    @property
    def height(self) -> float:
        return self.size.height

    def has_state(self, state: str) -> bool:
        return state in self.stable_states


@dataclass(frozen=True)
class BoxModel:
    """A lid-free shoe box: inner size (l, w, h) m, wall thickness m, cardboard friction and elasticity."""

    name: str
    file: str
    size: tuple[float, float, float]
    wall: float
    friction: float
    elasticity: float
    description: str = ""


# ------------------------------------------------------------------------------------------ names


def shoe_names() -> tuple[str, ...]:
    """Names of the shoe types shipped in the catalogue, sorted."""
    return tuple(sorted(p.stem for p in (CATALOGUE_DIR / "shoes").glob("*.yaml")))


def box_names() -> tuple[str, ...]:
    """Names of the box types shipped in the catalogue, sorted."""
    return tuple(sorted(p.stem for p in (CATALOGUE_DIR / "boxes").glob("*.yaml")))


def _resolve(name_or_path: str | Path, kind: str) -> Path:
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or "/" in text or isinstance(name_or_path, Path):
        path = Path(name_or_path)
    else:
        path = CATALOGUE_DIR / kind / f"{text}.yaml"
    if not path.is_file():
        known = shoe_names() if kind == "shoes" else box_names()
        what = "shoe" if kind == "shoes" else "box"
        raise CatalogueError(path, "(file)", f"no such {what} file; catalogue names: {', '.join(known)}")
    return path


@dataclass(frozen=True)
class CatalogueIndex:
    """The catalogue's index (``catalogue.yaml``): what commands use when no shoe type is named."""

    file: str
    default_shoe: str
    """The type ``cell run``, ``cell devices --sim`` and the bench use when none is given."""


def load_index(path: str | Path = INDEX_FILE) -> CatalogueIndex:
    """Read and validate the catalogue's index; the type it names must be a catalogue shoe file."""
    path = Path(path)
    if not path.is_file():
        raise CatalogueError(path, "(file)", "no catalogue index file")
    r = _Reader(path, _read(path))
    r.check_keys({"default_shoe"})
    known = shoe_names()
    default = r.text("default_shoe")
    if default not in known:
        raise r.fail("default_shoe", f"no shoe type '{default}' in the catalogue (known: {', '.join(known)})")
    return CatalogueIndex(str(path), default)


@cache
def _shipped_index() -> CatalogueIndex:
    return load_index(INDEX_FILE)


def default_shoe() -> str:
    """The shoe type commands use when none is given (``default_shoe`` of ``catalogue.yaml``)."""
    return _shipped_index().default_shoe


@cache
def paper_shoes() -> tuple[str, ...]:
    """The paper's shoe types in the paper's order (the ``shoes`` table of domain/paper_tables.json): what
    the bench measures and synthetic training scenes draw. Each must be a catalogue shoe file."""
    from domain import paper

    names = tuple(paper.table("shoes"))
    for name in names:
        if name not in shoe_names():
            raise CatalogueError(CATALOGUE_DIR / "shoes" / f"{name}.yaml", "(file)",
                                 f"the paper's type '{name}' (domain/{paper.TABLES_FILE}) has no catalogue shoe file")
    return names


def _read(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise CatalogueError(path, "(file)", f"not valid YAML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise CatalogueError(path, "(file)", f"not a text file (UTF-8): byte {exc.start} cannot be decoded") from None
    except OSError as exc:
        raise CatalogueError(path, "(file)", f"cannot be read: {exc}") from None
    if not isinstance(data, dict):
        raise CatalogueError(path, "(file)", "top level must be a mapping of keys")
    return data


# ------------------------------------------------------------------------------------- validation


class _Reader:
    """Typed access to one file's mapping that reports file and dotted key on every problem."""

    def __init__(self, path: Path, data: dict[str, Any], prefix: str = "") -> None:
        self.path, self.data, self.prefix = path, data, prefix

    def key(self, name: str) -> str:
        return f"{self.prefix}{name}"

    def fail(self, name: str, problem: str) -> CatalogueError:
        return CatalogueError(self.path, self.key(name), problem)

    def check_keys(self, required: set[str], optional: set[str] = frozenset()) -> None:  # type: ignore[assignment]
        """Unknown keys first (a misspelt key is also a missing one: name the typo, not its effect), with
        the closest allowed key as a hint; then missing keys."""
        allowed = sorted(required | set(optional))
        for name in sorted(str(k) for k in self.data if k not in allowed):
            close = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise self.fail(name, f"unknown key{hint} (allowed: {', '.join(allowed)})")
        for name in sorted(required - set(self.data)):
            raise self.fail(name, "missing")

    def sub(self, name: str) -> _Reader:
        value = self.data.get(name)
        if not isinstance(value, dict):
            raise self.fail(name, "must be a mapping")
        return _Reader(self.path, value, f"{self.key(name)}.")

    def number(self, name: str, lo: float, hi: float) -> float:
        value = self.data.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(name, f"must be a number, got {value!r}")
        if not lo <= float(value) <= hi:
            raise self.fail(name, f"must be in [{lo}, {hi}], got {value}")
        return float(value)

    def text(self, name: str, default: str | None = None) -> str:
        value = self.data.get(name, default)
        if not isinstance(value, str) or not value:
            raise self.fail(name, "must be a non-empty string")
        return value

    def choice(self, name: str, choices: tuple[str, ...]) -> str:
        value = self.data.get(name)
        if value not in choices:
            raise self.fail(name, f"must be one of {', '.join(choices)}, got {value!r}")
        return str(value)

    def flag(self, name: str, default: bool) -> bool:
        value = self.data.get(name, default)
        if not isinstance(value, bool):
            raise self.fail(name, f"must be true or false, got {value!r}")
        return value

    def numbers(self, name: str, count: int, lo: float, hi: float, what: str) -> tuple[float, ...]:
        """A list of ``count`` numbers (``count`` 0: any non-empty length), each in [lo, hi]."""
        value = self.data.get(name)
        if (not isinstance(value, list) or (len(value) != count if count else not value)
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise self.fail(name, f"must be {what}, got {value!r}")
        for v in value:
            if not lo <= float(v) <= hi:
                raise self.fail(name, f"every value must be in [{lo}, {hi}], got {v}")
        return tuple(float(v) for v in value)

    def rgb(self, name: str) -> Rgb:
        r, g, b = self.numbers(name, 3, 0, 255, "[red, green, blue], each 0..255")
        return (r, g, b)

    def spread(self, name: str, lo: float, hi: float) -> MaterialSpread:
        value = self.data.get(name)
        if (not isinstance(value, list) or len(value) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
            raise self.fail(name, f"must be [mean, sd], got {value!r}")
        mean, sd = float(value[0]), float(value[1])
        if not lo <= mean <= hi:
            raise self.fail(name, f"mean must be in [{lo}, {hi}], got {mean}")
        if sd < 0:
            raise self.fail(name, f"sd must be >= 0, got {sd}")
        return MaterialSpread(mean, sd, lo, hi)

    def appearance(self, name: str) -> ShoeAppearance:
        """The ``appearance:`` mapping (docs/simulator.md): colours, drawn shapes, the inside/outside cue."""
        a = self.sub(name)
        a.check_keys({"colours_rgb", "toe", "heel", "sole_band", "side_cue"},
                     {"heel_post", "tread", "collar_opening", "laces", "straps"})
        colours = a.sub("colours_rgb")
        colours.check_keys({"upper", "sole", "lining"})
        cue = a.sub("side_cue")
        cue.check_keys({"inside_arch_rise", "inside_shade"}, {"outside_mark_rgb"})
        if ("collar_opening" in a.data) == ("straps" in a.data):
            raise a.fail("collar_opening", "give exactly one of collar_opening (a closed upper) and straps "
                                           "(an open upper held by straps)")
        opening = None
        if "collar_opening" in a.data:
            c, hl, hw = a.numbers("collar_opening", 3, 0.0, 1.0,
                                  "[centre, half length, half width] as fractions of length and width")
            opening = (c, hl, hw)
        straps = a.numbers("straps", 0, 0.0, 0.94, "a non-empty list of strap positions, fractions of the "
                                                  "length from the heel") if "straps" in a.data else ()
        if a.flag("heel_post", False) and a.data.get("heel") != "raised":
            raise a.fail("heel_post", "a heel post holds up a raised heel seat: it needs heel: raised")
        if straps and "laces" in a.data:
            raise a.fail("laces", "laces need a closed upper (collar_opening), not straps")
        return ShoeAppearance(
            upper=colours.rgb("upper"), sole=colours.rgb("sole"), lining=colours.rgb("lining"),
            toe=a.choice("toe", TOES), heel=a.choice("heel", HEELS), heel_post=a.flag("heel_post", False),
            sole_band=a.number("sole_band", 0.02, 0.6), tread=a.flag("tread", True), collar_opening=opening,
            laces=a.flag("laces", False), straps=straps,
            inside_arch_rise=cue.number("inside_arch_rise", 0.0, 0.6),
            inside_shade=cue.number("inside_shade", 0.3, 1.2),
            outside_mark=cue.rgb("outside_mark_rgb") if "outside_mark_rgb" in cue.data else None)

    def nominal_size(self, name: str, length: float) -> ShoeSize:
        """``nominal_size_mm: [length, width, height]``, the length within NOMINAL_LENGTH_TOLERANCE of ``length``."""
        lm, wm, hm = self.numbers(name, 3, 20, 1000, "[length, width, height] in mm, each in [20, 1000]")
        if abs(lm / 1000.0 - length) > NOMINAL_LENGTH_TOLERANCE * length:
            raise self.fail(name, f"length {lm} mm must be within {100 * NOMINAL_LENGTH_TOLERANCE:.0f} % of "
                                  f"length_mm ({length * 1000:g} mm)")
        return ShoeSize(lm / 1000.0, wm / 1000.0, hm / 1000.0)

    def polygons(self, name: str) -> tuple[Polygon, ...]:
        value = self.data.get(name)
        if not isinstance(value, list) or not value:
            raise self.fail(name, "must be a non-empty list of polygons, each a list of [y_mm, z_mm] points")
        if all(isinstance(p, list) and len(p) == 2 and all(isinstance(c, (int, float)) for c in p) for p in value):
            value = [value]  # a single polygon given directly
        polys = []
        for i, poly in enumerate(value):
            where = f"{name}[{i}]"
            if (not isinstance(poly, list) or len(poly) < 3 or not all(
                    isinstance(p, list) and len(p) == 2 and all(
                        isinstance(c, (int, float)) and not isinstance(c, bool) for c in p) for p in poly)):
                raise self.fail(where, "must be a list of at least 3 [y_mm, z_mm] points")
            pts = np.array(poly, dtype=float) / 1000.0
            if _signed_area(pts) == 0.0:
                raise self.fail(where, "polygon has zero area")
            hull = _convex_hull(pts)
            if len(hull) != len(_dedupe(pts)) or abs(abs(_signed_area(hull)) - abs(_signed_area(pts))) > 1e-9:
                raise self.fail(where, "polygon must be convex (split a concave outline into convex parts)")
            polys.append(tuple((float(a), float(b)) for a, b in pts))
        return tuple(polys)


def load_shoe(name_or_path: str | Path) -> ShoeModel:
    """Load a shoe type by catalogue name or file path; raises CatalogueError if invalid."""
    path = _resolve(name_or_path, "shoes")
    r = _Reader(path, _read(path))
    r.check_keys({"name", "length_mm", "mass_g", "default_box", "stable_states", "nominal_size_mm", "appearance",
                  "section", "material", "handling"}, {"description"})
    name = r.text("name")
    states = r.data["stable_states"]
    if not isinstance(states, list) or not states or any(s not in STATES for s in states):
        raise r.fail("stable_states", f"must be a non-empty list of {list(STATES)}, got {states!r}")
    if "side" not in states:
        raise r.fail("stable_states", "every shoe needs a stable side state (the packed state)")
    default_box = r.text("default_box")
    if default_box not in box_names():  # else a box file, relative to this shoe file's folder
        box_file = Path(default_box) if Path(default_box).is_absolute() else path.parent / default_box
        if not box_file.is_file():
            raise r.fail("default_box", f"no box type '{default_box}' (catalogue names: {', '.join(box_names())}; "
                                        f"nor a file {box_file})")
        default_box = str(box_file)

    sec = r.sub("section")
    sec.check_keys({"sole_mm", "upper_mm", "sole_mass_fraction"}, {"corner_radius_mm", "mid_height_fraction"})
    sole, upper = sec.polygons("sole_mm"), sec.polygons("upper_mm")
    mat = r.sub("material")
    mat.check_keys({"sole", "upper"})
    msole, mupper = mat.sub("sole"), mat.sub("upper")
    msole.check_keys({"friction", "elasticity"})
    mupper.check_keys({"friction", "elasticity", "compliance"})
    hand = r.sub("handling")
    hand.check_keys({"contact_offset_mm", "placement_error_mm"})

    length = r.number("length_mm", 50, 500) / 1000.0
    nominal_size = r.nominal_size("nominal_size_mm", length)
    appearance = r.appearance("appearance")
    model = ShoeModel(
        name=name, file=str(path), length=length,
        mass=r.number("mass_g", 20, 3000) / 1000.0, default_box=default_box, stable_states=frozenset(states),
        sole=sole, upper=upper, sole_mass_fraction=sec.number("sole_mass_fraction", 0.0, 1.0),
        corner_radius=sec.number("corner_radius_mm", 0.0, 20.0) / 1000.0 if "corner_radius_mm" in sec.data else 0.002,
        sole_friction=msole.spread("friction", 0.05, 2.0), sole_elasticity=msole.spread("elasticity", 0.0, 0.95),
        upper_friction=mupper.spread("friction", 0.05, 2.0),
        upper_elasticity=mupper.spread("elasticity", 0.0, 0.95),
        upper_compliance=mupper.spread("compliance", 0.0, 0.95),
        contact_offset=hand.number("contact_offset_mm", 0.0, 60.0) / 1000.0,
        placement_error=hand.number("placement_error_mm", 0.0, 30.0) / 1000.0,
        appearance=appearance, nominal_size=nominal_size,
        description=str(r.data.get("description", "")),
        mid_height_fraction=sec.number("mid_height_fraction", 0.2, 1.0) if "mid_height_fraction" in sec.data else 0.75)
    hull = np.array(model.outline)
    if abs(float(hull[:, 1].min())) > 1e-6:
        raise sec.fail("sole_mm", f"the sole's lowest point must lie on z = 0 (shoe frame), got "
                                  f"{hull[:, 1].min() * 1000:.1f} mm")
    if not _inside(np.array(model.com), hull):
        raise sec.fail("sole_mass_fraction", "centre of mass falls outside the section outline")
    return model


def load_box(name_or_path: str | Path) -> BoxModel:
    """Load a box type by catalogue name or file path; raises CatalogueError if invalid."""
    path = _resolve(name_or_path, "boxes")
    r = _Reader(path, _read(path))
    r.check_keys({"name", "size_mm", "wall_mm"}, {"friction", "elasticity", "description"})
    size = r.data["size_mm"]
    if (not isinstance(size, list) or len(size) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and 20 <= v <= 1000 for v in size)):
        raise r.fail("size_mm", f"must be [length, width, height] in mm, each in [20, 1000], got {size!r}")
    if size[0] < size[1]:
        raise r.fail("size_mm", "length (long side, box X) must be >= width")
    return BoxModel(name=r.text("name"), file=str(path), size=tuple(float(v) / 1000.0 for v in size),  # type: ignore[arg-type]
                    wall=r.number("wall_mm", 0.5, 30) / 1000.0,
                    friction=r.number("friction", 0.05, 2.0) if "friction" in r.data else 0.6,
                    elasticity=r.number("elasticity", 0.0, 0.95) if "elasticity" in r.data else 0.1,
                    description=str(r.data.get("description", "")))


# -------------------------------------------------------------------------------------- geometry


def _dedupe(points: np.ndarray) -> np.ndarray:
    out: list[np.ndarray] = []
    for p in points:
        if not out or np.linalg.norm(p - out[-1]) > 1e-9:
            out.append(p)
    if len(out) > 1 and np.linalg.norm(out[0] - out[-1]) <= 1e-9:
        out.pop()
    return np.array(out)


def _signed_area(points: np.ndarray) -> float:
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _convex_hull(points: np.ndarray) -> np.ndarray:
    """Monotone-chain hull, counter-clockwise, collinear points dropped."""
    pts = sorted({(round(float(a), 12), round(float(b), 12)) for a, b in points})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _polygon_centroid(points: np.ndarray) -> tuple[np.ndarray, float]:
    x, y = points[:, 0], points[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    area = 0.5 * float(cross.sum())
    cx = float(((x + xn) * cross).sum()) / (6 * area)
    cy = float(((y + yn) * cross).sum()) / (6 * area)
    return np.array([cx, cy]), abs(area)


def _union_centroid(polys: tuple[Polygon, ...]) -> tuple[np.ndarray, float]:
    """Area-weighted centroid of several polygons (overlaps counted twice; keep parts disjoint)."""
    total, acc = 0.0, np.zeros(2)
    for poly in polys:
        c, a = _polygon_centroid(np.array(poly))
        total += a
        acc += a * c
    return (acc / total if total > 0 else acc), total


def _inside(point: np.ndarray, hull: np.ndarray) -> bool:
    for i in range(len(hull)):
        a, b = hull[i], hull[(i + 1) % len(hull)]
        if (b[0] - a[0]) * (point[1] - a[1]) - (b[1] - a[1]) * (point[0] - a[0]) < 0:
            return False
    return True

"""The toppling equations of the paper (Algorithm 1, eqs. 9-12s) and the gripper arc they describe.

Notation of the paper: W and H are the shoe's own width and height. Lying on its side the shoe's
section is H across and W up; standing (top state) it is W across and H up. In terms of what
perception reports *as the shoe lies now* (``across``, ``up``): side state W = up, H = across; top
state W = across, H = up. In both cases the toppling angle is atan(across / up), the rotation about
the bottom edge that brings the centre of mass over that edge.

The model (derivation in docs/skills.md): the fingertip (TCP) touches the shoe at a contact point
at distance r from the toppling edge; the gripper turns by alpha about its base (the flange), a
distance L = L_gripper from the fingertip, while the shoe turns by theta about the edge. The
fingertip must start and end on the contact point, so both arcs share their chord:
r sin(theta/2) = L sin(alpha/2) (eqs. 9, 11). The gripper's initial tilt from vertical follows from
the chord direction (eqs. 10, 12), and the fingertip circle must stay above the table
(eqs. 10s, 12s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


class ToppleGeometryError(ValueError):
    """The shoe or gripper size makes the toppling equations meaningless (message says which)."""


def _positive(name: str, value: float) -> float:
    if not math.isfinite(value) or value <= 0.0:
        raise ToppleGeometryError(f"{name} must be a positive finite length, got {value}")
    return value


def side_toppling_angle(w: float, h: float) -> float:
    """Algorithm 1, side state: theta_1 = atan(H / W)."""
    return math.atan(_positive("H", h) / _positive("W", w))


def top_toppling_angle(w: float, h: float) -> float:
    """Algorithm 1, top state: theta_2 = atan(W / H)."""
    return math.atan(_positive("W", w) / _positive("H", h))


def _chord_alpha(r: float, theta: float, length: float) -> float:
    s = r * math.sin(theta / 2.0) / _positive("L_gripper", length)
    if s > 1.0:
        raise ToppleGeometryError(
            f"the gripper ({length:.3f} m) is too short for a {r:.3f} m contact radius "
            f"turned by {math.degrees(theta):.1f} deg"
        )
    return 2.0 * math.asin(s)


def eq9_alpha1(w: float, theta1: float, length: float) -> float:
    """Eq. 9: W sin(theta_1/2) = L sin(alpha_1/2), solved for alpha_1."""
    return _chord_alpha(_positive("W", w), theta1, length)


def eq10_beta1(alpha1: float, theta1: float) -> float:
    """Eq. 10: beta_1 = alpha_1/2 + theta_1/2."""
    return alpha1 / 2.0 + theta1 / 2.0


def eq10s_beta1_max(w: float, length: float) -> float:
    """Eq. 10s: L cos(beta_1max) + W = L; a shoe as tall as the gripper is long leaves no tilt."""
    c = 1.0 - _positive("W", w) / _positive("L_gripper", length)
    return math.acos(max(-1.0, c))


def eq11_alpha2(w: float, h: float, theta2: float, length: float) -> float:
    """Eq. 11: sqrt((W/2)^2 + H^2) sin(theta_2/2) = L sin(alpha_2/2), solved for alpha_2."""
    r = math.hypot(_positive("W", w) / 2.0, _positive("H", h))
    return _chord_alpha(r, theta2, length)


def eq12_beta2(alpha2: float, theta2: float, w: float, h: float) -> float:
    """Eq. 12: beta_2 = alpha_2/2 + theta_2/2 - atan((W/2) / H)."""
    return alpha2 / 2.0 + theta2 / 2.0 - math.atan((w / 2.0) / h)


def eq12s_beta2_max(h: float, length: float) -> float:
    """Eq. 12s: L cos(beta_2max) + H = L."""
    c = 1.0 - _positive("H", h) / _positive("L_gripper", length)
    return math.acos(max(-1.0, c))


@dataclass(frozen=True)
class ToppleAngles:
    """theta (shoe turn), alpha (gripper turn), beta (initial tilt), beta_max, in rad."""

    theta: float
    alpha: float
    beta: float
    beta_max: float

    @property
    def feasible(self) -> bool:
        return self.beta <= self.beta_max


def side_angles(w: float, h: float, length: float) -> ToppleAngles:
    """sideAngle of Algorithm 1: side -> top (W = shoe width, vertical now; H = shoe height, across now)."""
    theta = side_toppling_angle(w, h)
    alpha = eq9_alpha1(w, theta, length)
    return ToppleAngles(theta, alpha, eq10_beta1(alpha, theta), eq10s_beta1_max(w, length))


def top_angles(w: float, h: float, length: float) -> ToppleAngles:
    """topAngle of Algorithm 1: top -> side (W = shoe width, across now; H = shoe height, vertical now)."""
    theta = top_toppling_angle(w, h)
    alpha = eq11_alpha2(w, h, theta, length)
    return ToppleAngles(theta, alpha, eq12_beta2(alpha, theta, w, h), eq12s_beta2_max(h, length))


@dataclass(frozen=True)
class GripperArc:
    """The rotation in the section plane (u along the toppling direction, v up, origin at the toppling edge).

    ``center`` is the gripper's rotation centre (the flange), ``phi_start``/``phi_end`` the angles
    of the fingertip seen from it (rad, counter-clockwise from +u); the fingertip moves from
    ``contact`` to ``contact_end`` = contact turned by theta about the edge.
    """

    center: NDArray[np.float64]
    phi_start: float
    phi_end: float
    contact: NDArray[np.float64]
    contact_end: NDArray[np.float64]
    length: float

    @property
    def tilt_start(self) -> float:
        """Tilt of the gripper from straight down at the start (rad, positive = base leans towards +u)."""
        return -math.pi / 2 - self.phi_start if self.phi_start < 0 else 3 * math.pi / 2 - self.phi_start

    def fingertip(self, phi: float) -> NDArray[np.float64]:
        return self.center + self.length * np.array([math.cos(phi), math.sin(phi)])

    def lowest_height(self) -> float:
        """Lowest point of the full fingertip circle (eqs. 10s/12s ask for it to stay above the table)."""
        return float(self.center[1] - self.length)


def gripper_arc(contact: NDArray[np.float64], theta: float, length: float) -> GripperArc:
    """Rotation centre and sweep of a fingertip that follows ``contact`` (u, v from the edge) turned by theta.

    The shoe turns clockwise in (u, v) (towards +u). The centre lies above the chord at
    L cos(alpha/2) from its midpoint, which makes the two arcs share their end points (eqs. 9, 11).
    """
    p0 = np.asarray(contact, dtype=float)
    c, s = math.cos(-theta), math.sin(-theta)
    p1 = np.array([c * p0[0] - s * p0[1], s * p0[0] + c * p0[1]])
    chord = p1 - p0
    half = float(np.linalg.norm(chord)) / 2.0
    if half > length:
        raise ToppleGeometryError("the chord is longer than the gripper's diameter of rotation")
    n = np.array([-chord[1], chord[0]]) / (2.0 * half)
    if n[1] < 0:
        n = -n
    center = (p0 + p1) / 2.0 + n * math.sqrt(length**2 - half**2)
    phi0 = math.atan2(p0[1] - center[1], p0[0] - center[0])
    phi1 = math.atan2(p1[1] - center[1], p1[0] - center[0])
    if phi1 < phi0:
        phi1 += 2 * math.pi
    return GripperArc(center, phi0, phi1, p0, p1, length)

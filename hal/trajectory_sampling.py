"""Where a joint trajectory puts the arm at any time: the one interpolation every arm executes.

The simulated arm moves along it, a real arm's driver streams it (servoJ at the controller's rate) and
the bench projects it into the section simulator, so what is commanded, simulated and sent is one curve.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from hal.messages import JointTrajectory


def sample_trajectory(traj: JointTrajectory, t: NDArray[np.float64]) -> tuple[NDArray[np.float64],
                                                                             NDArray[np.float64]]:
    """Positions and velocities (len(t) x 6) of ``traj`` at times ``t`` (clipped to the trajectory).

    Cubic Hermite between points when every point has ``qd`` (what ruckig samples give), else
    piecewise linear; the arm executes exactly this.
    """
    times, q = traj.times(), traj.positions()
    t = np.clip(np.asarray(t, dtype=float), 0.0, times[-1])
    if len(times) == 1:
        return np.repeat(q[:1], len(t), axis=0), np.zeros((len(t), q.shape[1]))
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = (times[i + 1] - times[i])[:, None]
    s = (t[:, None] - times[i][:, None]) / h
    q0, q1 = q[i], q[i + 1]
    if all(p.qd is not None for p in traj.points):
        v = np.array([p.qd for p in traj.points])
        v0, v1 = v[i] * h, v[i + 1] * h
        s2, s3 = s * s, s * s * s
        pos = ((2 * s3 - 3 * s2 + 1) * q0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * q1 + (s3 - s2) * v1)
        vel = ((6 * s2 - 6 * s) * q0 + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * q1 + (3 * s2 - 2 * s) * v1) / h
        return pos, vel
    return q0 + s * (q1 - q0), np.broadcast_to((q1 - q0) / h, q0.shape).copy()

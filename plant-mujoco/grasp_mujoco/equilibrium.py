"""The grip that holds a scenario's object still at its target (no controller): the least-norm
fingertip forces that balance the springs there, plus the internal force along the contact line
that makes the larger friction angle smallest (the paper's min-max, by a scan over k). Used by
tools/pitfalls.py and the tests to load the contacts as the controller does at the end of a run.
"""

from __future__ import annotations

import math

import numpy as np

from .scenario import Scenario


def angle_deg(f: np.ndarray, n: np.ndarray) -> float:
    """Angle between a fingertip force and the inward normal, degrees."""
    return math.degrees(math.atan2(abs(f[0] * n[1] - f[1] * n[0]), f @ n))


def equilibrium_grip(s: Scenario) -> list[float]:
    """Fingertip forces [f1x, f1y, f2x, f2y] that hold the object still at its target: the
    least-norm forces that balance the springs, plus the internal force along the contact line
    that makes the larger friction angle smallest."""
    x, _, y, _, phi, _ = s.target
    kx, ky, kphi = s.stiffness
    xr, yr, phir = s.rest_pose
    c, sn = math.cos(phi), math.sin(phi)
    p = [
        np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]])
        for q in (cc.position_m for cc in s.contacts)
    ]
    n = [
        np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]])
        for q in (cc.normal for cc in s.contacts)
    ]
    g = np.array(
        [
            [1.0, 0.0, 1.0, 0.0],
            [0.0, 1.0, 0.0, 1.0],
            [-p[0][1], p[0][0], -p[1][1], p[1][0]],
        ]
    )
    wrench = np.array([kx * (x - xr), ky * (y - yr), kphi * (phi - phir)])
    fe = np.linalg.pinv(g) @ wrench
    u = (p[0] - p[1]) / np.linalg.norm(p[0] - p[1])
    best, best_k = math.inf, 0.0
    for k in np.linspace(-20.0, 20.0, 40001):
        f1, f2 = fe[:2] + k * u, fe[2:] - k * u
        if f1 @ n[0] <= 0 or f2 @ n[1] <= 0:
            continue
        worst = max(angle_deg(f1, n[0]), angle_deg(f2, n[1]))
        if worst < best:
            best, best_k = worst, float(k)
    f1, f2 = fe[:2] + best_k * u, fe[2:] - best_k * u
    return [float(f1[0]), float(f1[1]), float(f2[0]), float(f2[1])]

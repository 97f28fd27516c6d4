"""The grip that holds a scenario's object still at its target (no controller), as the
controller's force distribution does at the end of a run. Used by tools/pitfalls.py and the tests
to load the contacts as the controller does.

* Two contacts: the least-norm fingertip forces that balance the springs there, plus the
  internal force along the contact line that makes the larger friction angle smallest (the
  paper's min-max, by a scan over k).
* More contacts: the least total normal force with every force ``grip.margin_deg`` inside its
  friction cone and every normal force at most ``grip.max_force_n`` (the least-squeeze policy of
  the k-finger controller), a linear programme solved by scipy's HiGHS, independent of the
  controller's own solver.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import linprog

from .scenario import Scenario


class NoGrip(ValueError):
    """No force within the limits holds the object at its target."""


def angle_deg(f: np.ndarray, n: np.ndarray) -> float:
    """Angle between a fingertip force and the inward normal, degrees."""
    return math.degrees(math.atan2(abs(f[0] * n[1] - f[1] * n[0]), f @ n))


def _at_target(s: Scenario) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Contact points and inward normals in the base frame at the target, and the wrench
    ``[fx, fy, tau]`` the fingers must apply there (the springs' pull reversed)."""
    x, _, y, _, phi, _ = s.target
    kx, ky, kphi = s.stiffness
    xr, yr, phir = s.rest_pose
    c, sn = math.cos(phi), math.sin(phi)

    def rot(q: tuple[float, float]) -> np.ndarray:
        return np.array([c * q[0] - sn * q[1], sn * q[0] + c * q[1]])

    p = [rot(cc.position_m) for cc in s.contacts]
    n = [rot(cc.normal) for cc in s.contacts]
    wrench = np.array([kx * (x - xr), ky * (y - yr), kphi * (phi - phir)])
    return p, n, wrench


def grasp_matrix(p: list[np.ndarray]) -> np.ndarray:
    """``G`` (3 x 2k): the wrench about the centre of mass of forces ``[f1x, f1y, ...]`` at
    points ``p`` (base frame, relative to the centre of mass)."""
    cols = []
    for q in p:
        cols.append([1.0, 0.0, -q[1]])
        cols.append([0.0, 1.0, q[0]])
    return np.array(cols).T


def equilibrium_grip(s: Scenario) -> list[float]:
    """Fingertip forces ``[f1x, f1y, f2x, f2y, ...]`` that hold the object still at its target
    (module docstring); raises :class:`NoGrip` when there is none within the limits."""
    if s.n_contacts == 2:
        return _two_finger_min_max(s)
    return _least_squeeze(s)


def _two_finger_min_max(s: Scenario) -> list[float]:
    p, n, wrench = _at_target(s)
    g = grasp_matrix(p)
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


def _least_squeeze(s: Scenario) -> list[float]:
    p, n, wrench = _at_target(s)
    k = len(p)
    # Each force in its contact frame, f_i = a_i n_i + b_i t_i (t_i = perp(n_i)); variables
    # [a_1, b_1, ..., a_k, b_k].
    t = [np.array([-q[1], q[0]]) for q in n]
    basis = np.zeros((2 * k, 2 * k))
    for i in range(k):
        basis[2 * i : 2 * i + 2, 2 * i] = n[i]
        basis[2 * i : 2 * i + 2, 2 * i + 1] = t[i]
    a_eq = grasp_matrix(p) @ basis
    slope = math.tan(math.atan(s.mu) - math.radians(s.grip_margin_deg))
    a_ub = np.zeros((2 * k, 2 * k))
    for i in range(k):
        # |b_i| <= slope a_i
        a_ub[2 * i, [2 * i, 2 * i + 1]] = [-slope, 1.0]
        a_ub[2 * i + 1, [2 * i, 2 * i + 1]] = [-slope, -1.0]
    cost = np.zeros(2 * k)
    cost[0::2] = 1.0
    bounds = [(0.0, s.grip_max_force_n) if j % 2 == 0 else (None, None) for j in range(2 * k)]
    r = linprog(
        cost,
        A_ub=a_ub,
        b_ub=np.zeros(2 * k),
        A_eq=a_eq,
        b_eq=wrench,
        bounds=bounds,
        method="highs",
    )
    if r.status != 0:
        raise NoGrip(f"no grip holds {s.name} at its target within the limits: {r.message}")
    f = basis @ r.x
    return [float(v) for v in f]

"""The MuJoCo plant: one control period with a held command, and what the contacts did.

Per MuJoCo step (``PhysicsOptions.timestep_s``, several per control period) the fingertip
motors get the commanded forces through the finger rule below, MuJoCo steps, and the contacts
are read back from ``mjData.contact`` and ``mj_contactForce``:

* touching: a contact between the fingertip and the object exists with a positive normal force;
* slipping: touching, and the tangential force is at the friction-cone limit
  (``|f_t| >= (1 - SLIP_FORCE_MARGIN) mu f_n``) or the tangential velocity of the fingertip
  relative to the object's material point under it exceeds ``SLIP_SPEED_M_S``.

Counters follow plant-sim's: a contact loss is a step in which a contact that touched stops
touching; a slip event is a control period in which the contact slipped at some step; a
saturation is a period in which the actuator limit clipped a command.

The finger rule (a real finger is position-controlled around its force loop; a MuJoCo body
driven by a bare force flies away when it loses contact): a fingertip that touches and is
commanded to push gets the commanded force. A fingertip commanded to pull, which a point
contact cannot do, hovers ``HOVER_GAP_M`` off its face (a PD law on the tip's mass, relative to
the face, keeping its place along the face); a fingertip commanded to push that does not touch
approaches its face (the same law with a target just inside it) until the contact forms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from .model import PhysicsOptions, mjcf
from .scenario import Scenario

SLIP_FORCE_MARGIN = 1e-3
"""A contact whose tangential force is within this fraction of the cone limit slips."""
SLIP_SPEED_M_S = 1e-3
"""A touching fingertip sliding faster than this over the object's surface slips."""
HOVER_GAP_M = 5e-4
"""Gap between a hovering fingertip (commanded to pull) and its face."""
APPROACH_DEPTH_M = 2e-4
"""Target depth of an approaching fingertip (inside its face, so the contact forms)."""
FOLLOW_HZ = 200.0
"""Natural frequency of the hover and approach law (critically damped)."""


@dataclass
class Counters:
    """Cumulative event counters per contact (as plant-sim's ``EventCounters``)."""

    n: int = 2
    """Number of contacts."""
    slip_events: list[int] = field(default_factory=list)
    contact_losses: list[int] = field(default_factory=list)
    saturations: list[int] = field(default_factory=list)

    def __post_init__(self) -> None:
        for counts in (self.slip_events, self.contact_losses, self.saturations):
            counts.extend([0] * (self.n - len(counts)))


@dataclass
class StepReport:
    """What happened during one control period."""

    applied_n: list[float]
    """Mean contact force on the object over the period, base frame, [f1x, f1y, f2x, f2y, ...],
    N (two entries per contact)."""
    touching: list[bool]
    """The contact touched at every step of the period."""
    slipping: list[bool]
    """The contact slipped at some step of the period."""
    saturated: list[bool]
    """The actuator limit clipped the command."""
    max_friction_angle_deg: list[float]
    """Largest angle between contact force and normal over the period's steps (0: no touch)."""
    max_slip_speed_m_s: list[float]
    """Largest tangential slip speed over the period's touching steps."""


def limit_force(f: tuple[float, float], limit_n: float | None) -> tuple[tuple[float, float], bool]:
    """The command scaled down to the actuator limit along its own direction (plant-sim's rule)."""
    if limit_n is None:
        return f, False
    mag = math.hypot(f[0], f[1])
    if mag > limit_n:
        k = limit_n / mag
        return (f[0] * k, f[1] * k), True
    return f, False


class MujocoPlant:
    """The scenario's object and fingertips in MuJoCo."""

    def __init__(self, s: Scenario, options: PhysicsOptions | None = None) -> None:
        self.scenario = s
        self.options = options or PhysicsOptions()
        self.xml = mjcf(s, self.options)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qpos_obj = [m.jnt_qposadr[m.joint(n).id] for n in ("x", "y", "phi")]
        self._qvel_obj = [m.jnt_dofadr[m.joint(n).id] for n in ("x", "y", "phi")]
        k = self.n = s.n_contacts
        self._tip_geom = [m.geom(f"tip{i + 1}").id for i in range(k)]
        self._finger_of_geom = {g: i for i, g in enumerate(self._tip_geom)}
        self._object_body = m.body("object").id
        self._finger_body = [m.body(f"finger{i + 1}").id for i in range(k)]
        self._finger_dof = [
            [m.jnt_dofadr[m.joint(f"finger{i + 1}_{a}").id] for a in ("x", "y")] for i in range(k)
        ]
        self._finger_qpos = [
            [m.jnt_qposadr[m.joint(f"finger{i + 1}_{a}").id] for a in ("x", "y")] for i in range(k)
        ]
        self._tip_qpos0 = [
            (float(m.body_pos[b][0]), float(m.body_pos[b][1])) for b in self._finger_body
        ]
        x, vx, y, vy, phi, w = s.initial_state
        d = self.data
        for adr, v in zip(self._qpos_obj, (x, y, phi), strict=True):
            d.qpos[adr] = v
        for adr, v in zip(self._qvel_obj, (vx, vy, w), strict=True):
            d.qvel[adr] = v
        mujoco.mj_forward(m, d)
        self.time_s = 0.0
        self.touching = [True] * k
        self.counters = Counters(k)
        self._force6 = np.zeros(6)
        self._kp = (2.0 * math.pi * FOLLOW_HZ) ** 2
        self._kd = 2.0 * (2.0 * math.pi * FOLLOW_HZ)

    def state(self) -> list[float]:
        """``[x, vx, y, vy, phi, omega]`` of the object, m, m/s, rad, rad/s."""
        q, v = self.data.qpos, self.data.qvel
        (ax, ay, ap), (bx, by, bp) = self._qpos_obj, self._qvel_obj
        return [
            float(q[ax]),
            float(v[bx]),
            float(q[ay]),
            float(v[by]),
            float(q[ap]),
            float(v[bp]),
        ]

    def fingertip_position(self, i: int) -> tuple[float, float]:
        """Centre of fingertip ``i``, base frame, m (from qpos: after mj_step, mjData's
        Cartesian positions are those of the step's start)."""
        x0, y0 = self._tip_qpos0[i]
        qx, qy = self._finger_qpos[i]
        return (x0 + float(self.data.qpos[qx]), y0 + float(self.data.qpos[qy]))

    def tip_on_face(self, i: int) -> tuple[float, float]:
        """Where fingertip ``i`` is on its face: (along the tangent from the contact point, depth
        of the tip's surface into the face), object frame, m."""
        x, _, y, _, phi, _ = self.state()
        c, sn = math.cos(phi), math.sin(phi)
        tx, ty = self.fingertip_position(i)
        dx, dy = tx - x, ty - y
        local = (c * dx + sn * dy, -sn * dx + c * dy)
        rx, ry = self.scenario.contacts[i].position_m
        nx, ny = self.scenario.contacts[i].normal
        ox, oy = local[0] - rx, local[1] - ry
        return (ox * -ny + oy * nx, ox * nx + oy * ny + self.options.fingertip_radius_m)

    def _follow(
        self, i: int, gap_m: float, q: list[float], v: list[float], cs: tuple[float, float]
    ) -> tuple[float, float]:
        """PD force that brings fingertip ``i`` to ``gap_m`` off its face (negative: inside),
        keeping its place along the face (clamped to the face less the tip radius)."""
        s, o = self.scenario, self.options
        (ax, ay, _), (bx, by, bp) = self._qpos_obj, self._qvel_obj
        x, y, vx, vy, w = q[ax], q[ay], v[bx], v[by], v[bp]
        c, sn = cs
        rx, ry = s.contacts[i].position_m
        nx, ny = s.contacts[i].normal
        r = (c * rx - sn * ry, sn * rx + c * ry)
        n = (c * nx - sn * ny, sn * nx + c * ny)
        t = (-n[1], n[0])
        px, py = self._tip_qpos0[i]
        fx_dof, fy_dof = self._finger_dof[i]
        tip = (px + q[self._finger_qpos[i][0]], py + q[self._finger_qpos[i][1]])
        along = (tip[0] - x - r[0]) * t[0] + (tip[1] - y - r[1]) * t[1]
        room = max(o.face_half_length_m - o.fingertip_radius_m, 0.0)
        along = max(-room, min(room, along))
        back = o.fingertip_radius_m + gap_m
        target = (
            x + r[0] + along * t[0] - back * n[0],
            y + r[1] + along * t[1] - back * n[1],
        )
        arm = (target[0] - x, target[1] - y)
        v_target = (vx - w * arm[1], vy + w * arm[0])
        # Feed-forward: the acceleration of the target point (rigid-body motion of the object at
        # the last step), so the tip keeps its gap while the object accelerates.
        acc = self.data.qacc
        ax_, ay_, al = float(acc[bx]), float(acc[by]), float(acc[bp])
        a_target = (ax_ - al * arm[1] - w * w * arm[0], ay_ + al * arm[0] - w * w * arm[1])
        mf = o.fingertip_mass_kg
        return (
            mf
            * (
                a_target[0] + self._kp * (target[0] - tip[0]) + self._kd * (v_target[0] - v[fx_dof])
            ),
            mf
            * (
                a_target[1] + self._kp * (target[1] - tip[1]) + self._kd * (v_target[1] - v[fy_dof])
            ),
        )

    def _contacts(
        self, q: list[float], v: list[float], cs: tuple[float, float]
    ) -> tuple[list[bool], list[list[float]], list[float], list[float]]:
        """Per fingertip: touching, force on the object (base frame), friction angle (deg) and
        tangential slip speed (m/s), from MuJoCo's contacts after a step."""
        m, d = self.model, self.data
        n = self.n
        touching = [False] * n
        force = [[0.0, 0.0] for _ in range(n)]
        ratio = [0.0] * n
        slip = [0.0] * n
        ncon = d.ncon
        if ncon == 0:
            return touching, force, ratio, slip
        (ax, ay, _), (bx, by, bp) = self._qpos_obj, self._qvel_obj
        x, y, vx, vy, w = q[ax], q[ay], v[bx], v[by], v[bp]
        c, sn = cs
        con = d.contact
        geoms = con.geom.tolist()
        frames = con.frame.tolist()
        positions = con.pos.tolist()
        f6 = self._force6
        finger_of = self._finger_of_geom
        for k in range(ncon):
            g1, g2 = geoms[k]
            if g1 in finger_of:
                i, sign = finger_of[g1], 1.0
            elif g2 in finger_of:
                i, sign = finger_of[g2], -1.0
            else:
                continue
            mujoco.mj_contactForce(m, d, k, f6)
            fn, ft1, ft2 = f6[0], f6[1], f6[2]
            if fn <= 0.0:
                continue
            fr = frames[k]
            # mj_contactForce is the force of geom1 on geom2 in the contact frame (the rows of
            # `frame`: normal, first and second tangent); the object is geom2 when the
            # fingertip is geom1.
            force[i][0] += sign * (fn * fr[0] + ft1 * fr[3] + ft2 * fr[6])
            force[i][1] += sign * (fn * fr[1] + ft1 * fr[4] + ft2 * fr[7])
            touching[i] = True
            ratio[i] = max(ratio[i], math.hypot(ft1, ft2) / fn)
            px, py = positions[k][0] - x, positions[k][1] - y
            fx_dof, fy_dof = self._finger_dof[i]
            rel_x = v[fx_dof] - (vx - w * py)
            rel_y = v[fy_dof] - (vy + w * px)
            nx, ny = self.scenario.contacts[i].normal
            tx, ty = -(sn * nx + c * ny), c * nx - sn * ny
            slip[i] = max(slip[i], abs(rel_x * tx + rel_y * ty))
        return touching, force, ratio, slip

    def step(self, command_n: list[float], period_s: float) -> StepReport:
        """Advances one control period holding ``command_n`` = [f1x, f1y, f2x, f2y, ...] (N, two
        entries per contact; entries beyond them are ignored)."""
        s, o = self.scenario, self.options
        m, d = self.model, self.data
        k = self.n
        n_steps = o.substeps(period_s)
        limited = []
        saturated = [False] * k
        for i in range(k):
            f = command_n[2 * i], command_n[2 * i + 1]
            if not (math.isfinite(f[0]) and math.isfinite(f[1])):
                f = (0.0, 0.0)  # a finger told nonsense lets go (plant-sim's rule)
            f, sat = limit_force(f, s.actuator_limit_n)
            limited.append(f)
            saturated[i] = sat
        mean = [0.0] * (2 * k)
        touching_all = [True] * k
        slip_any = [False] * k
        ratio_max = [0.0] * k
        slip_max = [0.0] * k
        slip_ratio = s.mu * (1.0 - SLIP_FORCE_MARGIN)
        normals = [c.normal for c in s.contacts]
        iphi = self._qpos_obj[2]
        ctrl = [0.0] * (2 * k)
        q = d.qpos.tolist()
        v = d.qvel.tolist()
        for _ in range(n_steps):
            cs = (math.cos(q[iphi]), math.sin(q[iphi]))
            for i in range(k):
                f = limited[i]
                nx, ny = normals[i]
                pushes = f[0] * (cs[0] * nx - cs[1] * ny) + f[1] * (cs[1] * nx + cs[0] * ny) > 0.0
                if (pushes and self.touching[i]) or not o.finger_rule:
                    u = f
                elif pushes:
                    u = self._follow(i, -APPROACH_DEPTH_M, q, v, cs)
                else:
                    u = self._follow(i, HOVER_GAP_M, q, v, cs)
                ctrl[2 * i] = u[0]
                ctrl[2 * i + 1] = u[1]
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d)
            q = d.qpos.tolist()
            v = d.qvel.tolist()
            cs = (math.cos(q[iphi]), math.sin(q[iphi]))
            touching, force, ratio, slip = self._contacts(q, v, cs)
            for i in range(k):
                if self.touching[i] and not touching[i]:
                    self.counters.contact_losses[i] += 1
                self.touching[i] = touching[i]
                touching_all[i] = touching_all[i] and touching[i]
                if touching[i]:
                    if ratio[i] >= slip_ratio or slip[i] > SLIP_SPEED_M_S:
                        slip_any[i] = True
                    slip_max[i] = max(slip_max[i], slip[i])
                    ratio_max[i] = max(ratio_max[i], ratio[i])
                mean[2 * i] += force[i][0] / n_steps
                mean[2 * i + 1] += force[i][1] / n_steps
        for i in range(k):
            if slip_any[i]:
                self.counters.slip_events[i] += 1
            if saturated[i]:
                self.counters.saturations[i] += 1
        self.time_s += period_s
        return StepReport(
            applied_n=mean,
            touching=touching_all,
            slipping=slip_any,
            saturated=saturated,
            max_friction_angle_deg=[math.degrees(math.atan(r)) for r in ratio_max],
            max_slip_speed_m_s=slip_max,
        )

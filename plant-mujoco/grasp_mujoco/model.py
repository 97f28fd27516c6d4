"""The MJCF model of a scenario: the planar object in its springs, one face and one fingertip per
contact (2 to 6).

* The object is one body with three joints, slide x, slide y and hinge phi about z, in that order
  (so ``qpos`` is the scenario's ``[x, y, phi]`` of the centre of mass). Each joint carries its
  environment spring (``stiffness``, ``springref`` = the rest pose) and no damping; gravity is
  off; the mass and the inertia about z are the scenario's (explicit ``<inertial>``: the geoms
  carry no mass).
* Each contact is a face: a thin box on the object whose outer side passes through the contact
  point with the inward normal of the scenario (box axes: tangent, normal, z).
* Each fingertip is a small sphere on two slide joints (x, y in the base frame, no rotation),
  driven by two motors whose controls are the forces the finger exerts, N. It starts against its
  face with a small penetration, so the contact exists in the first substep.
* Friction: the scenario's mu on every geom (condim 3, MuJoCo takes the larger of the pair).

The physics choices (time step, solref, cone, noslip) are in :class:`PhysicsOptions`; the
package README says why each default is what it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .scenario import Scenario


@dataclass(frozen=True)
class PhysicsOptions:
    """MuJoCo settings of the plant (defaults: plant-mujoco/README.md, "Physics choices")."""

    timestep_s: float = 2e-4
    """MuJoCo time step; the control period must be a whole number of them."""
    solref_timeconst_s: float = 4e-4
    """Contact time constant (solref[0]): twice the time step, MuJoCo's stiffest stable choice."""
    solref_dampratio: float = 1.0
    """Contact damping ratio (solref[1])."""
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.0005, 0.5, 2.0)
    """Contact impedance."""
    cone: str = "elliptic"
    """Friction cone: elliptic (exact Coulomb disc) or pyramidal."""
    impratio: float = 10.0
    """Frictional to normal impedance ratio (elliptic cones): stiffer friction, less creep."""
    noslip_iterations: int = 10
    """Post-solve iterations that remove the residual slip of sticking contacts."""
    fingertip_radius_m: float = 0.005
    fingertip_mass_kg: float = 0.001
    face_half_length_m: float = 0.015
    """Half-length of each face along its tangent, around the contact point."""
    face_half_thickness_m: float = 0.0025
    initial_penetration_m: float = 2e-5
    """The fingertip starts this deep in its face: a contact at exactly zero distance is not
    detected in the first substep."""
    finger_rule: bool = True
    """Hover a fingertip commanded to pull, bring back one that lost its face (plant.py);
    off: every command is applied to the fingertip as it is (a released tip flies away)."""

    def substeps(self, period_s: float) -> int:
        """MuJoCo steps per control period (the period must be a multiple of the time step)."""
        n = round(period_s / self.timestep_s)
        if n < 1 or abs(n * self.timestep_s - period_s) > 1e-9 * period_s:
            raise ValueError(
                f"the control period {period_s} s is not a multiple of the time step "
                f"{self.timestep_s} s"
            )
        return n


def rotate(v: tuple[float, float], phi: float) -> tuple[float, float]:
    """``v`` rotated by ``phi`` (rad, counter-clockwise)."""
    c, s = math.cos(phi), math.sin(phi)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def tangent_of(normal: tuple[float, float]) -> tuple[float, float]:
    """The normal rotated by +90 degrees (plant-sim's contact tangent)."""
    return (-normal[1], normal[0])


def fingertip_start(s: Scenario, o: PhysicsOptions, i: int) -> tuple[float, float]:
    """Where fingertip ``i`` starts (base frame): against its face at the initial pose."""
    x, _, y, _, phi, _ = s.initial_state
    c = s.contacts[i]
    p = rotate(c.position_m, phi)
    n = rotate(c.normal, phi)
    back = o.fingertip_radius_m - o.initial_penetration_m
    return (x + p[0] - back * n[0], y + p[1] - back * n[1])


def _f(v: float) -> str:
    return repr(float(v))


def mjcf(s: Scenario, o: PhysicsOptions) -> str:
    """The MJCF text of the scenario's plant."""
    kx, ky, kphi = s.stiffness
    xr, yr, phir = s.rest_pose
    tc, dr = o.solref_timeconst_s, o.solref_dampratio
    solimp = " ".join(_f(v) for v in o.solimp)
    faces = []
    for i, c in enumerate(s.contacts):
        n = c.normal
        t = tangent_of(n)
        b = o.face_half_thickness_m
        centre = (c.position_m[0] + b * n[0], c.position_m[1] + b * n[1])
        angle = math.atan2(t[1], t[0])
        faces.append(
            f'      <geom name="face{i + 1}" type="box" pos="{_f(centre[0])} {_f(centre[1])} 0" '
            f'axisangle="0 0 1 {_f(angle)}" '
            f'size="{_f(o.face_half_length_m)} {_f(b)} {_f(4 * o.fingertip_radius_m)}" '
            'contype="1" conaffinity="1" rgba="0.8 0.6 0.3 1"/>'
        )
    fingers = []
    for i in range(s.n_contacts):
        px, py = fingertip_start(s, o, i)
        fingers.append(
            f'    <body name="finger{i + 1}" pos="{_f(px)} {_f(py)} 0">\n'
            f'      <joint name="finger{i + 1}_x" type="slide" axis="1 0 0"/>\n'
            f'      <joint name="finger{i + 1}_y" type="slide" axis="0 1 0"/>\n'
            f'      <geom name="tip{i + 1}" type="sphere" size="{_f(o.fingertip_radius_m)}" '
            f'mass="{_f(o.fingertip_mass_kg)}" contype="2" conaffinity="1" '
            'rgba="0.2 0.4 0.9 1"/>\n'
            "    </body>"
        )
    x0, vx0, y0, vy0, phi0, w0 = s.initial_state
    del x0, vx0, y0, vy0, phi0, w0  # the initial state is set on mjData (see plant.py)
    motors = [
        f'    <motor name="f{i + 1}{a}" joint="finger{i + 1}_{a}"/>'
        for i in range(s.n_contacts)
        for a in ("x", "y")
    ]
    motor_xml = "\n".join(motors)
    face_xml = "\n".join(faces)
    finger_xml = "\n".join(fingers)
    return f"""<mujoco model="grasp-{s.name}">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{_f(o.timestep_s)}" gravity="0 0 0" integrator="implicitfast"
          cone="{o.cone}" impratio="{_f(o.impratio)}" noslip_iterations="{o.noslip_iterations}"/>
  <default>
    <geom condim="3" friction="{_f(s.mu)} 0 0" solref="{_f(tc)} {_f(dr)}" solimp="{solimp}"/>
  </default>
  <worldbody>
    <body name="object">
      <joint name="x" type="slide" axis="1 0 0" stiffness="{_f(kx)}" springref="{_f(xr)}"/>
      <joint name="y" type="slide" axis="0 1 0" stiffness="{_f(ky)}" springref="{_f(yr)}"/>
      <joint name="phi" type="hinge" axis="0 0 1" stiffness="{_f(kphi)}" springref="{_f(phir)}"/>
      <inertial pos="0 0 0" mass="{_f(s.mass_kg)}"
                diaginertia="{_f(s.inertia_kg_m2)} {_f(s.inertia_kg_m2)} {_f(s.inertia_kg_m2)}"/>
{face_xml}
    </body>
{finger_xml}
  </worldbody>
  <actuator>
{motor_xml}
  </actuator>
</mujoco>
"""

"""The MuJoCo plant's physics and its contact flags, without processes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from conftest import PAPER, TRIPOD

from grasp_mujoco.equilibrium import equilibrium_grip, grasp_matrix
from grasp_mujoco.model import PhysicsOptions, rotate, tangent_of
from grasp_mujoco.plant import HOVER_GAP_M, MujocoPlant, limit_force
from grasp_mujoco.scenario import Scenario, load

T = 1e-3


@pytest.fixture
def paper() -> Scenario:
    return load(PAPER)


@pytest.fixture
def tripod() -> Scenario:
    return load(TRIPOD)


def at_target(s: Scenario) -> Scenario:
    return dataclasses.replace(s, initial_state=tuple(s.target))


def rigid_body(s: Scenario, state: list[float], forces: list[float], seconds: float) -> list[float]:
    """plant-sim's model with the forces acting at the material contact points (RK4)."""

    def deriv(x: np.ndarray) -> np.ndarray:
        p = [rotate(c.position_m, x[4]) for c in s.contacts]
        fx, fy, tau = 0.0, 0.0, 0.0
        for i, q in enumerate(p):
            fx += forces[2 * i]
            fy += forces[2 * i + 1]
            tau += q[0] * forces[2 * i + 1] - q[1] * forces[2 * i]
        kx, ky, kp = s.stiffness
        xr, yr, pr = s.rest_pose
        return np.array(
            [
                x[1],
                (fx - kx * (x[0] - xr)) / s.mass_kg,
                x[3],
                (fy - ky * (x[2] - yr)) / s.mass_kg,
                x[5],
                (tau - kp * (x[4] - pr)) / s.inertia_kg_m2,
            ]
        )

    x = np.array(state, dtype=float)
    h = 1e-5
    for _ in range(round(seconds / h)):
        k1 = deriv(x)
        k2 = deriv(x + 0.5 * h * k1)
        k3 = deriv(x + 0.5 * h * k2)
        k4 = deriv(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return [float(v) for v in x]


def inside_cone_push(s: Scenario, magnitude: float, tangential: float) -> list[float]:
    out: list[float] = []
    for c in s.contacts:
        n, t = c.normal, tangent_of(c.normal)
        out += [magnitude * (n[0] + tangential * t[0]), magnitude * (n[1] + tangential * t[1])]
    return out


def test_forces_inside_the_cone_reach_the_object_as_in_the_rigid_body_model(
    paper: Scenario,
) -> None:
    cmd = inside_cone_push(paper, 1.0, 0.5)
    pl = MujocoPlant(paper)
    for _ in range(20):
        r = pl.step(cmd, T)
        assert r.touching == [True, True] and r.slipping == [False, False]
    want = rigid_body(paper, list(paper.initial_state), cmd, 0.02)
    got = pl.state()
    # The 1 g fingertips ride along with the 50 g object: about 2 % of the force goes into them.
    for i in range(6):
        assert got[i] == pytest.approx(want[i], rel=0.05, abs=1e-6), (i, got, want)
    applied = r.applied_n
    assert applied == pytest.approx(cmd, rel=0.05)
    assert pl.counters.contact_losses == [0, 0]
    assert pl.counters.slip_events == [0, 0]


def test_the_equilibrium_grip_holds_the_object_without_creep(paper: Scenario) -> None:
    s = at_target(paper)
    grip = equilibrium_grip(s)
    pl = MujocoPlant(s)
    start = [pl.tip_on_face(i)[0] for i in range(2)]
    for _ in range(300):
        r = pl.step(grip, T)
        assert r.touching == [True, True] and r.slipping == [False, False]
    x, _, y, _, _, _ = pl.state()
    assert math.hypot(x - s.target[0], y - s.target[2]) < 1e-5
    for i in range(2):
        assert abs(pl.tip_on_face(i)[0] - start[i]) < 1e-6  # under 1 um in 0.3 s
        depth = pl.tip_on_face(i)[1]
        assert 0.0 < depth < 1e-4  # pressed in by under 0.1 mm
    assert max(r.max_friction_angle_deg) < math.degrees(math.atan(s.mu)) - 5.0


def test_without_noslip_and_impratio_the_tips_creep_and_the_grip_is_lost(paper: Scenario) -> None:
    s = at_target(paper)
    o = PhysicsOptions(noslip_iterations=0, impratio=1.0)
    pl = MujocoPlant(s, o)
    grip = equilibrium_grip(s)
    start = pl.tip_on_face(1)[0]
    for _ in range(100):
        pl.step(grip, T)
    assert abs(pl.tip_on_face(1)[0] - start) / 0.1 > 1e-3  # over 1 mm/s below the cone limit


def test_with_mujocos_default_solref_a_light_tip_sinks_into_the_face(paper: Scenario) -> None:
    s = at_target(paper)
    pl = MujocoPlant(s, PhysicsOptions(solref_timeconst_s=0.02))
    grip = equilibrium_grip(s)
    for _ in range(20):
        pl.step(grip, T)
    assert max(pl.tip_on_face(i)[1] for i in range(2)) > 1e-3


def test_a_tip_started_at_zero_penetration_misses_the_first_step(paper: Scenario) -> None:
    # At the target, rounding leaves the surfaces a hair apart: no contact in the first step.
    s = at_target(paper)
    pl = MujocoPlant(s, PhysicsOptions(initial_penetration_m=0.0))
    r = pl.step(equilibrium_grip(s), T)
    assert r.touching != [True, True]
    assert sum(pl.counters.contact_losses) >= 1


def test_a_pulling_command_loses_the_contact_and_the_tip_hovers_then_returns(
    paper: Scenario,
) -> None:
    s = at_target(paper)
    grip = equilibrium_grip(s)
    pl = MujocoPlant(s)
    n1 = s.contacts[0].normal
    pull = [-n1[0], -n1[1], grip[2], grip[3]]
    r = pl.step(pull, T)
    assert not r.touching[0] and r.touching[1]
    assert pl.counters.contact_losses == [1, 0]
    for _ in range(30):
        r = pl.step(pull, T)
        assert not r.touching[0]
    assert pl.tip_on_face(0)[1] == pytest.approx(-HOVER_GAP_M, abs=2e-5)
    assert r.applied_n[0] == r.applied_n[1] == 0.0
    touched = None
    for k in range(20):
        r = pl.step(grip, T)
        if r.touching[0]:
            touched = k
            break
    assert touched is not None and touched <= 5, touched
    assert pl.counters.contact_losses == [1, 0]


def test_without_the_finger_rule_a_released_tip_flies_away(paper: Scenario) -> None:
    s = at_target(paper)
    pl = MujocoPlant(s, PhysicsOptions(finger_rule=False))
    n1 = s.contacts[0].normal
    grip = equilibrium_grip(s)
    for _ in range(30):
        pl.step([-n1[0], -n1[1], grip[2], grip[3]], T)
    assert -pl.tip_on_face(0)[1] > 0.1  # over 10 cm in 30 ms


def test_a_command_outside_the_cone_slips_at_the_cone_limit(paper: Scenario) -> None:
    s = at_target(paper)
    grip = equilibrium_grip(s)
    n, t = s.contacts[1].normal, tangent_of(s.contacts[1].normal)
    # Finger 2 pushes 1 N along its normal and 2 N along the face: 63 degrees, cone 52.4.
    cmd = [grip[0], grip[1], n[0] + 2 * t[0], n[1] + 2 * t[1]]
    pl = MujocoPlant(s)
    r = pl.step(cmd, T)
    assert r.slipping[1]
    assert r.max_friction_angle_deg[1] == pytest.approx(math.degrees(math.atan(s.mu)), abs=0.1)
    assert pl.counters.slip_events[1] == 1


def test_the_actuator_limit_scales_a_command_along_its_direction() -> None:
    assert limit_force((3.0, 4.0), 2.5) == ((1.5, 2.0), True)
    assert limit_force((3.0, 4.0), None) == ((3.0, 4.0), False)
    assert limit_force((0.3, 0.4), 2.5) == ((0.3, 0.4), False)


def test_a_non_finite_command_lets_the_finger_go(paper: Scenario) -> None:
    pl = MujocoPlant(paper)
    cmd = inside_cone_push(paper, 1.0, 0.0)
    cmd[0] = math.nan
    r = pl.step(cmd, T)
    assert not r.touching[0] and r.touching[1]
    assert all(math.isfinite(v) for v in pl.state())


def test_two_runs_are_bit_for_bit_the_same(paper: Scenario) -> None:
    a, b = MujocoPlant(paper), MujocoPlant(paper)
    cmd = inside_cone_push(paper, 1.0, 0.3)
    for _ in range(50):
        ra, rb = a.step(cmd, T), b.step(cmd, T)
        assert ra == rb
    assert a.state() == b.state()


def test_the_tripod_grip_is_the_one_its_scenario_file_derives(tripod: Scenario) -> None:
    # scenarios/tripod.toml: finger 1 pushes up with its full 6 N, each side finger carries
    # (9 - 6) / 2 = 1.5 N up by friction, pressing (1.5 N) / tan(atan(0.5) - 2 deg) inward.
    f = equilibrium_grip(tripod)
    side = 1.5 / math.tan(math.atan(0.5) - math.radians(2.0))
    assert f == pytest.approx([0.0, 6.0, side, 1.5, -side, 1.5], abs=1e-6)
    p = [np.array(c.position_m) for c in tripod.contacts]
    assert grasp_matrix(p) @ np.array(f) == pytest.approx([0.0, 9.0, 0.0], abs=1e-9)


def test_the_tripod_holds_its_part_at_the_target_under_the_equilibrium_forces(
    tripod: Scenario,
) -> None:
    s = at_target(tripod)
    grip = equilibrium_grip(s)
    pl = MujocoPlant(s)
    assert pl.n == 3
    start = [pl.tip_on_face(i)[0] for i in range(3)]
    worst = [0.0, 0.0, 0.0]
    for _ in range(500):
        r = pl.step(grip, T)
        assert r.touching == [True, True, True] and r.slipping == [False, False, False]
        worst = [max(a, b) for a, b in zip(worst, r.max_friction_angle_deg, strict=True)]
    x, _, y, _, phi, _ = pl.state()
    # Against the 9 N spring force: held within 10 um and 0.1 mrad of the target for 0.5 s.
    assert math.hypot(x - s.target[0], y - s.target[2]) < 1e-5
    assert abs(phi) < 1e-4
    for i in range(3):
        assert abs(pl.tip_on_face(i)[0] - start[i]) < 1e-6  # no creep along the faces
        assert 0.0 < pl.tip_on_face(i)[1] < 1e-4
    assert pl.counters.contact_losses == [0, 0, 0]
    assert pl.counters.slip_events == [0, 0, 0]
    # The side fingers hold 2 degrees inside their 26.6 degree cones, as commanded (in the
    # first step, while the contacts form, up to 0.4 degrees more).
    cone = math.degrees(math.atan(s.mu))
    assert worst[0] < 1.0
    for i in (1, 2):
        assert worst[i] < cone - 1.5
        assert r.max_friction_angle_deg[i] == pytest.approx(cone - 2.0, abs=0.01)
    # The mean contact forces MuJoCo applied are the commanded ones (the tips are at rest).
    assert r.applied_n == pytest.approx(grip, abs=1e-3)


def test_two_of_the_tripods_fingers_cannot_hold_it(tripod: Scenario) -> None:
    # Finger 1 told to pull away: the side fingers alone, still at their grip, let the part
    # drop (the scenario's point: no two fingers hold it within the limit).
    s = at_target(tripod)
    grip = equilibrium_grip(s)
    pl = MujocoPlant(s)
    cmd = [0.0, -1.0, *grip[2:]]
    for _ in range(100):
        r = pl.step(cmd, T)
    assert not r.touching[0]
    assert pl.counters.contact_losses[0] == 1
    assert pl.counters.slip_events[1] > 0 and pl.counters.slip_events[2] > 0
    assert pl.state()[2] < s.target[2] - 5e-3  # fallen by over 5 mm in 0.1 s


def test_tripod_forces_inside_the_cones_reach_the_part_as_in_the_rigid_body_model(
    tripod: Scenario,
) -> None:
    # Finger 1 pushes 1 N up; the side fingers press 1 N inward and push 0.3 N up and down
    # along their faces, 16.7 degrees off their normals (cone 26.6): a lift and a turn.
    cmd = [0.0, 1.0, 1.0, 0.3, -1.0, -0.3]
    pl = MujocoPlant(tripod)
    for _ in range(20):
        r = pl.step(cmd, T)
        assert r.touching == [True] * 3 and r.slipping == [False] * 3
    want = rigid_body(tripod, list(tripod.initial_state), cmd, 0.02)
    got = pl.state()
    # The three 1 g tips ride along with the 50 g part (and add 3 % to its 3e-5 kg m^2 each on
    # their 30 mm levers): 6 to 9 % of the force goes into them, and as the part turns by 80
    # mrad they pull it sideways by 0.04 mm.
    for i in range(6):
        tol = 1e-4 if i % 2 == 0 else 1e-2
        assert got[i] == pytest.approx(want[i], rel=0.1, abs=tol), (i, got, want)
    # What reached the part is the command (within what the tips take).
    assert r.applied_n == pytest.approx(cmd, rel=0.1, abs=0.03)

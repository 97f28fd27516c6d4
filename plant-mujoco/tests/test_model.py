"""The MJCF model built from a scenario."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from conftest import ANTIPODAL, PAPER, TRIPOD

from grasp_mujoco.model import PhysicsOptions, fingertip_start, mjcf
from grasp_mujoco.plant import MujocoPlant
from grasp_mujoco.scenario import Scenario, load, parse


@pytest.fixture(params=[PAPER, ANTIPODAL, TRIPOD], ids=["paper", "antipodal", "tripod"])
def scenario(request: pytest.FixtureRequest) -> Scenario:
    return load(request.param)


def test_the_object_has_the_scenario_mass_inertia_and_springs(scenario: Scenario) -> None:
    m = mujoco.MjModel.from_xml_string(mjcf(scenario, PhysicsOptions()))
    body = m.body("object")
    assert body.mass[0] == pytest.approx(scenario.mass_kg)
    assert body.inertia[2] == pytest.approx(scenario.inertia_kg_m2)
    assert np.allclose(body.ipos, 0.0)
    assert list(m.opt.gravity) == [0.0, 0.0, 0.0]
    for name, axis, k, ref, kind in zip(
        ("x", "y", "phi"),
        ([1, 0, 0], [0, 1, 0], [0, 0, 1]),
        scenario.stiffness,
        scenario.rest_pose,
        (mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE),
        strict=True,
    ):
        j = m.joint(name)
        assert j.type[0] == kind
        assert list(j.axis) == axis
        assert j.stiffness[0] == pytest.approx(k)
        assert m.qpos_spring[j.qposadr[0]] == pytest.approx(ref)
        assert j.damping[0] == 0.0
    # The joints come in the order x, y, phi: qpos is the scenario's [x, y, phi].
    assert [m.joint(n).qposadr[0] for n in ("x", "y", "phi")] == [0, 1, 2]


def test_each_face_passes_through_its_contact_point_facing_out(scenario: Scenario) -> None:
    o = PhysicsOptions()
    m = mujoco.MjModel.from_xml_string(mjcf(scenario, o))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    for i, c in enumerate(scenario.contacts):
        g = m.geom(f"face{i + 1}")
        assert g.friction[0] == scenario.mu
        assert g.condim[0] == 3
        axes = d.geom_xmat[g.id].reshape(3, 3)
        normal_axis = axes[:, 1][:2]
        n = np.array(c.normal)
        # The box's thin axis is along the normal (either sign: the box is symmetric) ...
        assert abs(float(normal_axis @ n)) == pytest.approx(1.0)
        # ... and its outer side, half a thickness back from its centre, holds the point.
        outer = d.geom_xpos[g.id][:2] - o.face_half_thickness_m * n
        assert outer == pytest.approx(np.array(c.position_m), abs=1e-12)
        assert m.geom_size[g.id][0] == o.face_half_length_m


def test_fingertips_start_against_their_faces_and_touch_in_the_first_step(
    scenario: Scenario,
) -> None:
    o = PhysicsOptions()
    pl = MujocoPlant(scenario, o)
    for i in range(scenario.n_contacts):
        assert pl.fingertip_position(i) == pytest.approx(fingertip_start(scenario, o, i))
        along, depth = pl.tip_on_face(i)
        assert along == pytest.approx(0.0, abs=1e-12)
        assert depth == pytest.approx(o.initial_penetration_m, abs=1e-12)
    mujoco.mj_forward(pl.model, pl.data)
    assert pl.data.ncon == scenario.n_contacts
    # Each contact is between a fingertip and its own face.
    pairs = {(int(g1), int(g2)) for g1, g2 in pl.data.contact.geom.tolist()}
    want = {
        tuple(sorted((pl.model.geom(f"tip{i + 1}").id, pl.model.geom(f"face{i + 1}").id)))
        for i in range(scenario.n_contacts)
    }
    assert {tuple(sorted(p)) for p in pairs} == want
    assert sorted(pl.data.contact.dist.tolist())[0] < 0.0


def test_one_fingertip_per_contact_actuated_in_x_and_y(scenario: Scenario) -> None:
    m = mujoco.MjModel.from_xml_string(mjcf(scenario, PhysicsOptions()))
    k = scenario.n_contacts
    assert m.nu == 2 * k
    for i in range(k):
        for j, a in enumerate(("x", "y")):
            act = m.actuator(f"f{i + 1}{a}")
            assert act.id == 2 * i + j  # ctrl is [f1x, f1y, f2x, f2y, ...]
            assert m.actuator_trnid[act.id][0] == m.joint(f"finger{i + 1}_{a}").id
    # Nothing else: the object's three joints and two per fingertip.
    assert m.njnt == 3 + 2 * k
    assert m.nbody == 2 + k  # world, object, fingertips


def test_six_contacts_make_six_fingertips() -> None:
    extra = "".join(
        f"\n[[contacts]]\nposition_m = [{0.01 * (i + 1)}, 0.0]\nnormal = [1.0, 0.0]\n"
        for i in range(4)
    )
    s = parse(PAPER.read_text() + extra)
    pl = MujocoPlant(s)
    assert pl.n == 6 and pl.model.nu == 12
    r = pl.step([0.0] * 12, 1e-3)
    assert len(r.applied_n) == 12 and len(r.touching) == 6


def test_fingertips_do_not_collide_with_each_other(scenario: Scenario) -> None:
    m = mujoco.MjModel.from_xml_string(mjcf(scenario, PhysicsOptions()))
    tips = [m.geom(f"tip{i + 1}") for i in range(scenario.n_contacts)]
    for a in tips:
        for b in tips:
            if a.id != b.id:
                assert not (a.contype[0] & b.conaffinity[0])


def test_the_period_must_be_a_whole_number_of_steps() -> None:
    assert PhysicsOptions().substeps(1e-3) == 5
    with pytest.raises(ValueError, match="multiple"):
        PhysicsOptions(timestep_s=3e-4).substeps(1e-3)


def test_the_initial_state_is_the_scenarios() -> None:
    import dataclasses

    s = dataclasses.replace(load(PAPER), initial_state=(0.1, 0.2, -0.1, 0.3, 0.05, -0.4))
    pl = MujocoPlant(s)
    assert pl.state() == pytest.approx([0.1, 0.2, -0.1, 0.3, 0.05, -0.4])
    # The fingertips start on the rotated faces.
    for i in range(s.n_contacts):
        assert pl.tip_on_face(i)[1] == pytest.approx(PhysicsOptions().initial_penetration_m)
    assert math.isclose(pl.state()[4], 0.05)

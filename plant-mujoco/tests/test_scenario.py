"""Reading the scenario files."""

from __future__ import annotations

import math

import pytest
from conftest import ANTIPODAL, PAPER, TRIPOD

from grasp_mujoco.scenario import ScenarioError, load, parse


def test_the_paper_scenario_reads_as_the_rust_loader_does() -> None:
    s = load(PAPER)
    assert s.name == "paper"
    assert s.mass_kg == 0.05
    assert s.inertia_kg_m2 == 1.3202e-3
    assert s.stiffness == (15.0, 12.0, 0.3881)
    assert s.mu == 1.3
    assert s.cycles == 3000
    assert s.period_s == 1e-3
    assert s.contacts[0].position_m == (0.05, 0.07)
    for c in s.contacts:
        assert math.isclose(math.hypot(*c.normal), 1.0)
    assert s.actuator_limit_n is None
    assert s.on_command_timeout == "hold"
    assert not s.has_faults
    assert s.with_duration(0.5).cycles == 500


def test_the_antipodal_scenario_reads() -> None:
    s = load(ANTIPODAL)
    assert s.contacts[0].normal == (0.0, -1.0)
    assert s.contacts[1].normal == (0.0, 1.0)


def _paper_with(old: str, new: str) -> str:
    text = PAPER.read_text()
    assert old in text
    return text.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("mass_kg = 0.05", "mass_kg = -1.0", "object.mass_kg"),
        ("normal = [0.5, -0.8660254037844386]", "normal = [0.0, 0.0]", "contacts[0].normal"),
        ("\nmu = 1.3", "\nmu = nan", "friction.mu"),
        ("rate_hz = 1000.0", "rate_hz = 0.0", "control.rate_hz"),
        ("duration_s = 3.0", "", "run.duration_s"),
    ],
)
def test_a_bad_value_names_its_field(old: str, new: str, field: str) -> None:
    with pytest.raises(ScenarioError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse(_paper_with(old, new))


def test_the_tripod_has_three_contacts_in_the_file_order() -> None:
    s = load(TRIPOD)
    assert s.n_contacts == 3
    assert [c.position_m for c in s.contacts] == [(0.0, -0.03), (-0.03, 0.0), (0.03, 0.0)]
    assert [c.normal for c in s.contacts] == [(0.0, 1.0), (1.0, 0.0), (-1.0, 0.0)]
    assert s.mu == 0.5
    assert s.target == (0.0, 0.0, 0.1, 0.0, 0.0, 0.0)


def _contact(x: float) -> str:
    return f"\n[[contacts]]\nposition_m = [{x}, 0.0]\nnormal = [1.0, 0.0]\n"


def test_two_to_six_contacts_are_read_and_seven_or_one_refused() -> None:
    text = PAPER.read_text()
    for extra in range(5):
        s = parse(text + "".join(_contact(0.01 * (i + 1)) for i in range(extra)))
        assert s.n_contacts == 2 + extra
    with pytest.raises(ScenarioError, match="expected 2 to 6 contacts, found 7"):
        parse(text + "".join(_contact(0.01 * (i + 1)) for i in range(5)))
    first = text.index("[[contacts]]")
    second = text.index("[[contacts]]", first + 1)
    one = text[:second] + text[text.index("[friction]") :]
    with pytest.raises(ScenarioError, match="found 1"):
        parse(one)


def test_two_contacts_at_one_point_are_refused() -> None:
    text = PAPER.read_text() + _contact(0.01) + _contact(0.01)
    with pytest.raises(
        ScenarioError, match=r"contacts\[3\].position_m: coincides with contacts\[2\]"
    ):
        parse(text)

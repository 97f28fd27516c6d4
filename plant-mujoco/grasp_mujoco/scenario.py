"""The parts of a scenario file (config/src/scenario.rs, TOML) that the MuJoCo plant uses.

The Rust loader (grasp-config) is the reference: it validates every field and refuses unknown
keys. rt-loop loads the same file, so a scenario that reaches this plant has normally passed
that validation already; here each value the plant uses is checked again (finite, in range) so
a bad file fails with the field's name rather than deep inside MuJoCo.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .protocol import MAX_FINGERS as MAX_CONTACTS
from .protocol import MIN_FINGERS as MIN_CONTACTS


class ScenarioError(ValueError):
    """A scenario value the plant needs is missing or out of range (the message names it)."""


@dataclass(frozen=True)
class Contact:
    """One contact: the point on the object and the face's inward unit normal (object frame)."""

    position_m: tuple[float, float]
    normal: tuple[float, float]


@dataclass(frozen=True)
class Scenario:
    """What the plant needs of a scenario file."""

    name: str
    mass_kg: float
    inertia_kg_m2: float
    stiffness: tuple[float, float, float]
    rest_pose: tuple[float, float, float]
    contacts: tuple[Contact, ...]
    """2 to 6 contacts, in the file's order (finger i + 1 is ``contacts[i]``)."""
    mu: float
    grip_policy: str
    grip_margin_deg: float
    grip_max_force_n: float
    """Two contacts: the largest internal force; more: each finger's largest normal force, N."""
    rate_hz: float
    initial_state: tuple[float, ...]
    target: tuple[float, ...]
    duration_s: float
    sensor_noise_std: tuple[float, ...]
    sensor_quantum: tuple[float, ...]
    actuator_limit_n: float | None
    seed: int
    command_timeout_periods: int
    on_command_timeout: str
    liveness_check_periods: int
    has_faults: bool

    @property
    def n_contacts(self) -> int:
        """Number of contacts (fingers)."""
        return len(self.contacts)

    @property
    def period_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.rate_hz

    @property
    def cycles(self) -> int:
        """Control periods of the run (``Scenario::cycles``: duration times rate, rounded)."""
        return round(self.duration_s * self.rate_hz)

    def with_duration(self, duration_s: float) -> Scenario:
        """The same scenario with another run duration (``--duration-s``)."""
        _positive("run.duration_s", duration_s)
        return dataclasses.replace(self, duration_s=duration_s)


def _get(table: dict[str, Any], key: str, where: str) -> Any:
    if key not in table:
        raise ScenarioError(f"{where}{key}: missing")
    return table[key]


def _finite(name: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(f"{name}: must be a finite number (found {v!r})")
    return float(v)


def _positive(name: str, v: Any) -> float:
    x = _finite(name, v)
    if x <= 0.0:
        raise ScenarioError(f"{name}: must be a finite number > 0 (found {v!r})")
    return x


def _vector(name: str, v: Any, n: int, minimum: float | None = None) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        raise ScenarioError(f"{name}: expected {n} numbers")
    out = tuple(_finite(f"{name}[{i}]", x) for i, x in enumerate(v))
    if minimum is not None and any(x < minimum for x in out):
        raise ScenarioError(f"{name}: every component must be >= {minimum}")
    return out


def parse(text: str) -> Scenario:
    """Reads scenario text (TOML)."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"TOML: {e}") from e
    obj = _get(doc, "object", "")
    env = _get(doc, "environment", "")
    raw_contacts = _get(doc, "contacts", "")
    if not isinstance(raw_contacts, list) or not (
        MIN_CONTACTS <= len(raw_contacts) <= MAX_CONTACTS
    ):
        found = len(raw_contacts) if isinstance(raw_contacts, list) else "no list"
        raise ScenarioError(
            f"contacts: expected {MIN_CONTACTS} to {MAX_CONTACTS} contacts, found {found}"
        )
    contacts = []
    for i, c in enumerate(raw_contacts):
        pos = _vector(f"contacts[{i}].position_m", _get(c, "position_m", f"contacts[{i}]."), 2)
        nrm = _vector(f"contacts[{i}].normal", _get(c, "normal", f"contacts[{i}]."), 2)
        norm = math.hypot(nrm[0], nrm[1])
        if norm == 0.0:
            raise ScenarioError(f"contacts[{i}].normal: must not be zero")
        contacts.append(Contact((pos[0], pos[1]), (nrm[0] / norm, nrm[1] / norm)))
    for j, b in enumerate(contacts):
        for i, a in enumerate(contacts[:j]):
            if a.position_m == b.position_m:
                raise ScenarioError(
                    f"contacts[{j}].position_m: coincides with contacts[{i}]: two fingers at "
                    "one point"
                )
    run = _get(doc, "run", "")
    plant = doc.get("plant", {})
    watchdog = doc.get("watchdog", {})
    faults = doc.get("faults", {})
    limit = plant.get("actuator_limit_n")
    timeout_action = plant.get("on_command_timeout", "hold")
    if timeout_action not in ("hold", "release"):
        raise ScenarioError('plant.on_command_timeout: must be "hold" or "release"')
    name = _get(doc, "name", "")
    if not isinstance(name, str) or not name:
        raise ScenarioError("name: must be a non-empty string")
    rate = _positive("control.rate_hz", _get(_get(doc, "control", ""), "rate_hz", "control."))
    grip = _get(doc, "grip", "")
    policy = _get(grip, "policy", "grip.")
    if not isinstance(policy, str):
        raise ScenarioError("grip.policy: must be a string")
    margin = _finite("grip.margin_deg", _get(grip, "margin_deg", "grip."))
    if margin < 0.0:
        raise ScenarioError(f"grip.margin_deg: must be a finite number >= 0 (found {margin!r})")
    timeout_periods = int(plant.get("command_timeout_periods", 3))
    liveness = int(watchdog.get("liveness_check_periods", 10))
    if timeout_periods < 1 or liveness < 1:
        raise ScenarioError("plant.command_timeout_periods, watchdog.liveness_check_periods: >= 1")
    return Scenario(
        name=name,
        mass_kg=_positive("object.mass_kg", _get(obj, "mass_kg", "object.")),
        inertia_kg_m2=_positive("object.inertia_kg_m2", _get(obj, "inertia_kg_m2", "object.")),
        stiffness=_vector(  # type: ignore[arg-type]
            "environment.stiffness", _get(env, "stiffness", "environment."), 3, minimum=0.0
        ),
        rest_pose=_vector(  # type: ignore[arg-type]
            "environment.rest_pose", _get(env, "rest_pose", "environment."), 3
        ),
        contacts=tuple(contacts),
        mu=_positive("friction.mu", _get(_get(doc, "friction", ""), "mu", "friction.")),
        grip_policy=policy,
        grip_margin_deg=margin,
        grip_max_force_n=_positive("grip.max_force_n", _get(grip, "max_force_n", "grip.")),
        rate_hz=rate,
        initial_state=_vector("run.initial_state", _get(run, "initial_state", "run."), 6),
        target=_vector("run.target", _get(run, "target", "run."), 6),
        duration_s=_positive("run.duration_s", _get(run, "duration_s", "run.")),
        sensor_noise_std=_vector(
            "plant.sensor_noise_std", plant.get("sensor_noise_std", [0.0] * 6), 6, minimum=0.0
        ),
        sensor_quantum=_vector(
            "plant.sensor_quantum", plant.get("sensor_quantum", [0.0] * 6), 6, minimum=0.0
        ),
        actuator_limit_n=None if limit is None else _positive("plant.actuator_limit_n", limit),
        seed=int(plant.get("seed", 1)),
        command_timeout_periods=timeout_periods,
        on_command_timeout=timeout_action,
        liveness_check_periods=liveness,
        has_faults=bool(faults.get("inject")),
    )


def load(path: Path) -> Scenario:
    """Reads a scenario file."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise ScenarioError(f"{path}: {e.strerror}") from e
    try:
        return parse(text)
    except ScenarioError as e:
        raise ScenarioError(f"{path}: {e}") from e

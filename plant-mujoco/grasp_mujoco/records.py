"""trajectory.csv and plant-summary.json in the shapes of ``grasp_records::TrajectoryRow`` and
``grasp_records::PlantSummary`` (records/src/lib.rs), checked against records/record-schema.json,
which a Rust test generates from those types: a column or key that drifts fails here first.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from .protocol import MAX_FINGERS, REPO_ROOT

SCHEMA_FILE = REPO_ROOT / "records" / "record-schema.json"

_FIRST_TWO: tuple[str, ...] = (
    "t_s",
    "x_m",
    "vx_m_s",
    "y_m",
    "vy_m_s",
    "phi_rad",
    "omega_rad_s",
    "f1x_n",
    "f1y_n",
    "f2x_n",
    "f2y_n",
    "fe1x_n",
    "fe1y_n",
    "fe2x_n",
    "fe2y_n",
    "k_n",
    "theta1_before_deg",
    "theta2_before_deg",
    "theta1_deg",
    "theta2_deg",
    "grip_status",
    "k_source",
    "force_limited",
    "touching1",
    "touching2",
    "slipping1",
    "slipping2",
    "applied1x_n",
    "applied1y_n",
    "applied2x_n",
    "applied2y_n",
    "late",
)


def _finger_columns(i: int) -> tuple[str, ...]:
    """The ten columns of finger ``i`` >= 3, after ``late`` (protocol v2)."""
    return (
        f"f{i}x_n",
        f"f{i}y_n",
        f"fe{i}x_n",
        f"fe{i}y_n",
        f"theta{i}_before_deg",
        f"theta{i}_deg",
        f"touching{i}",
        f"slipping{i}",
        f"applied{i}x_n",
        f"applied{i}y_n",
    )


TRAJECTORY_COLUMNS: tuple[str, ...] = _FIRST_TWO + tuple(
    c for i in range(3, MAX_FINGERS + 1) for c in _finger_columns(i)
)
"""The columns of trajectory.csv, in order (the fields of ``TrajectoryRow``): fingers 1 and 2 and
``late``, then ten for each of fingers 3 to 6, empty when the run has fewer fingers."""

BIT_COLUMNS = frozenset(
    [
        "force_limited",
        "late",
        *(f"{b}{i}" for b in ("touching", "slipping") for i in range(1, MAX_FINGERS + 1)),
    ]
)
INTEGER_COLUMNS = frozenset(("grip_status", "k_source"))
OPTIONAL_COLUMNS = frozenset(c for i in range(3, MAX_FINGERS + 1) for c in _finger_columns(i))
"""The columns left empty when the run has fewer fingers than theirs."""


def trajectory_row(
    t_s: float,
    state: Sequence[float],
    forces_n: Sequence[float],
    equilibrating_n: Sequence[float],
    k_n: float,
    theta_before_deg: Sequence[float],
    theta_deg: Sequence[float],
    grip_status: int,
    k_source: int,
    force_limited: int,
    touching: Sequence[bool],
    slipping: Sequence[bool],
    applied_n: Sequence[float],
    late: bool,
) -> tuple[Any, ...]:
    """One row of :data:`TRAJECTORY_COLUMNS` for a run of ``len(touching)`` fingers (the force
    sequences have two entries per finger at least, the angle ones one); None for the columns of
    absent fingers."""
    f, fe, a = forces_n, equilibrating_n, applied_n
    tb, th = theta_before_deg, theta_deg
    row: tuple[Any, ...] = (
        t_s,
        *state,
        *f[:4],
        *fe[:4],
        k_n,
        *tb[:2],
        *th[:2],
        grip_status,
        k_source,
        force_limited,
        *touching[:2],
        *slipping[:2],
        *a[:4],
        late,
    )
    n = len(touching)
    for i in range(2, MAX_FINGERS):
        if i < n:
            row += (
                f[2 * i],
                f[2 * i + 1],
                fe[2 * i],
                fe[2 * i + 1],
                tb[i],
                th[i],
                touching[i],
                slipping[i],
                a[2 * i],
                a[2 * i + 1],
            )
        else:
            row += (None,) * 10
    return row


class SchemaError(ValueError):
    """A record does not have the shape of its Rust type."""


def load_schema(path: Path = SCHEMA_FILE) -> dict[str, Any]:
    """Reads records/record-schema.json."""
    with open(path, encoding="utf-8") as f:
        schema: dict[str, Any] = json.load(f)
    return schema


def check_trajectory_columns(schema: dict[str, Any]) -> list[str]:
    """Differences between :data:`TRAJECTORY_COLUMNS` and the Rust ``TrajectoryRow``."""
    t = schema["trajectory_csv"]
    problems = []
    if list(TRAJECTORY_COLUMNS) != t["columns"]:
        problems.append(f"trajectory.csv columns: here {TRAJECTORY_COLUMNS}, Rust {t['columns']}")
    if set(t["bit_columns"]) != BIT_COLUMNS:
        problems.append("trajectory.csv 0/1 columns differ")
    if set(t["integer_columns"]) != INTEGER_COLUMNS:
        problems.append("trajectory.csv integer columns differ")
    if set(t.get("optional_columns", [])) != OPTIONAL_COLUMNS:
        problems.append("trajectory.csv optional (empty when absent) columns differ")
    return problems


def _check(value: Any, shape: Any, path: str, enums: dict[str, list[str]]) -> list[str]:
    if isinstance(shape, dict) and shape.get("type") == "object":
        if not isinstance(value, dict):
            return [f"{path}: expected an object"]
        want, have = set(shape["keys"]), set(value)
        problems = []
        if want - have:
            problems.append(f"{path or 'plant-summary'}: missing keys {sorted(want - have)}")
        if have - want:
            problems.append(f"{path or 'plant-summary'}: unknown keys {sorted(have - want)}")
        for k in sorted(want & have):
            sub = f"{path}.{k}" if path else k
            problems += _check(value[k], shape["keys"][k], sub, enums)
        return problems
    if isinstance(shape, dict) and shape.get("type") == "array":
        if not isinstance(value, list):
            return [f"{path}: expected an array"]
        problems = []
        for i, v in enumerate(value):
            problems += _check(v, shape["items"], f"{path}[{i}]", enums)
        return problems
    kinds = str(shape).split("|")
    if value is None:
        return [] if "null" in kinds else [f"{path}: null is not allowed"]
    if "boolean" in kinds and isinstance(value, bool):
        return []
    if isinstance(value, bool):
        return [f"{path}: expected {shape}, found a boolean"]
    if "integer" in kinds and isinstance(value, int) and value >= 0:
        return []
    if "number" in kinds and isinstance(value, (int, float)):
        return []
    if "string" in kinds and isinstance(value, str):
        allowed = enums.get(path)
        if allowed is not None and value not in allowed:
            return [f"{path}: {value!r} is not one of {allowed}"]
        return []
    return [f"{path}: expected {shape}, found {type(value).__name__}"]


def check_plant_summary(summary: dict[str, Any], schema: dict[str, Any]) -> list[str]:
    """Differences between a plant summary and the Rust ``PlantSummary`` (empty: it fits)."""
    return _check(summary, schema["plant_summary"], "", schema["enums"])


def quantiles_us(values_ns: Sequence[int]) -> dict[str, float | int]:
    """p50, p99, p999, max and count of nanosecond values, in microseconds (``Quantiles``).

    Nearest rank, as hdrhistogram's ``value_at_quantile`` (which rounds to its 3 significant
    digits; these are exact).
    """
    if not values_ns:
        return {"p50": 0.0, "p99": 0.0, "p999": 0.0, "max": 0.0, "samples": 0}
    v = sorted(values_ns)

    def at(q: float) -> float:
        rank = max(1, math.ceil(q * len(v)))
        return v[rank - 1] / 1000.0

    return {
        "p50": at(0.5),
        "p99": at(0.99),
        "p999": at(0.999),
        "max": v[-1] / 1000.0,
        "samples": len(v),
    }


def _cell(name: str, v: Any) -> str:
    if v is None:
        if name not in OPTIONAL_COLUMNS:
            raise SchemaError(f"trajectory.csv column {name} must not be empty")
        return ""
    if name in BIT_COLUMNS:
        return "1" if v else "0"
    if name in INTEGER_COLUMNS:
        return str(int(v))
    x = float(v)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return repr(x)


def write_trajectory(path: Path, rows: Iterable[Sequence[Any]]) -> None:
    """Writes trajectory.csv: a header of :data:`TRAJECTORY_COLUMNS`, then one row a period."""
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(TRAJECTORY_COLUMNS)
        for r in rows:
            if len(r) != len(TRAJECTORY_COLUMNS):
                raise SchemaError(f"a trajectory row has {len(r)} values")
            w.writerow([_cell(n, v) for n, v in zip(TRAJECTORY_COLUMNS, r, strict=True)])


def write_json(path: Path, value: Any) -> None:
    """Writes a JSON record (pretty, final newline)."""
    with open(path, "w", encoding="utf-8") as f:
        json.dump(value, f, indent=2, allow_nan=False)
        f.write("\n")

"""trajectory.csv and plant-summary.json against the Rust record types (record-schema.json)."""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path
from typing import Any

import pytest
from conftest import PAPER, TRIPOD

from grasp_mujoco import records as r
from grasp_mujoco.link import WaitMode
from grasp_mujoco.plant import MujocoPlant
from grasp_mujoco.rt import RtGrant
from grasp_mujoco.run import Outcome, Peer, RunConfig, plant_summary
from grasp_mujoco.scenario import load


def test_the_trajectory_columns_are_those_of_trajectory_row() -> None:
    assert r.check_trajectory_columns(r.load_schema()) == []
    # The 32 columns of two fingers and `late`, then ten for each of fingers 3 to 6.
    assert len(r.TRAJECTORY_COLUMNS) == 32 + 4 * 10
    names = list(r.TRAJECTORY_COLUMNS)
    assert names.index("late") == 31
    assert names[32:42] == [
        "f3x_n",
        "f3y_n",
        "fe3x_n",
        "fe3y_n",
        "theta3_before_deg",
        "theta3_deg",
        "touching3",
        "slipping3",
        "applied3x_n",
        "applied3y_n",
    ]
    assert names[-1] == "applied6y_n"


class _Never:
    def is_set(self) -> bool:
        return False


def _summary(mode: str = "realtime", path: Path = PAPER) -> dict[str, Any]:
    s = load(path)
    cfg = RunConfig(scenario=s, run_id="t", mode=mode, wait=WaitMode.EVENT)
    peer = Peer(cfg, _Never(), [1500, 2500])
    peer.events.push("command_timeout", 3)
    o = Outcome(
        cycles=2,
        late_commands=0,
        command_timeouts=0,
        deadline_misses=0,
        send_errors=0,
        latency_ns=[1500, 2500],
        lateness_ns=[],
        step_ns=[100_000],
        peer=peer,
        plant=MujocoPlant(s),
        rows=[],
        grant=RtGrant(memory_locked=True),
        max_friction_angle_deg=[0.0] * s.n_contacts,
        max_slip_speed_m_s=[0.0] * s.n_contacts,
        max_tip_along_face_m=[0.0] * s.n_contacts,
        max_rotation_rad=0.0,
    )
    return plant_summary(cfg, o)


def test_the_plant_summary_has_the_keys_and_types_of_plant_summary() -> None:
    schema = r.load_schema()
    for mode in ("lockstep", "realtime"):
        for path in (PAPER, TRIPOD):
            assert r.check_plant_summary(_summary(mode, path), schema) == []


def test_a_summary_that_drifts_is_reported() -> None:
    schema = r.load_schema()
    good = _summary()
    bad = copy.deepcopy(good)
    del bad["controller"]["returns"]
    bad["extra"] = 1
    bad["wait"] = "busy_poll"
    bad["cycles"] = None
    bad["latency_us"]["p50"] = "fast"
    problems = r.check_plant_summary(bad, schema)
    text = "\n".join(problems)
    assert "controller: missing keys ['returns']" in text
    assert "unknown keys ['extra']" in text
    assert "wait: 'busy_poll' is not one of" in text
    assert "cycles: null is not allowed" in text
    assert "latency_us.p50" in text
    nullable = copy.deepcopy(good)
    nullable["peak_rss_kb"] = None
    nullable["rt"]["pinned_cpu"] = None
    assert r.check_plant_summary(nullable, schema) == []


def test_quantiles_are_nearest_rank_in_microseconds() -> None:
    q = r.quantiles_us(list(range(1000, 101_000, 1000)))
    assert q == {"p50": 50.0, "p99": 99.0, "p999": 100.0, "max": 100.0, "samples": 100}
    assert r.quantiles_us([])["samples"] == 0


def test_trajectory_cells_are_written_as_the_rust_reader_expects(tmp_path: Path) -> None:
    row: list[Any] = [0.001 * i for i in range(len(r.TRAJECTORY_COLUMNS))]
    names = list(r.TRAJECTORY_COLUMNS)
    row[names.index("theta1_deg")] = math.nan
    row[names.index("grip_status")] = 2
    row[names.index("k_source")] = 4
    for b in r.BIT_COLUMNS:
        row[names.index(b)] = True
    path = tmp_path / "trajectory.csv"
    r.write_trajectory(path, [row, row])
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == names
    assert len(rows) == 2
    assert rows[0]["theta1_deg"] == "NaN"
    assert rows[0]["grip_status"] == "2"
    assert all(rows[0][b] == "1" for b in r.BIT_COLUMNS)
    assert float(rows[0]["x_m"]) == row[1]


def _row(n: int) -> tuple[Any, ...]:
    return r.trajectory_row(
        0.5,
        [1.0, 2.0, 3.0, 4.0, 5.0, 6.0],
        [10.0 + i for i in range(12)],
        [20.0 + i for i in range(12)],
        -3.5,
        [30.0 + i for i in range(n)],
        [40.0 + i for i in range(n)],
        1,
        2,
        0,
        [True] * n,
        [i % 2 == 1 for i in range(n)],
        [50.0 + i for i in range(2 * n)],
        True,
    )


def test_absent_fingers_leave_their_columns_empty(tmp_path: Path) -> None:
    path = tmp_path / "trajectory.csv"
    r.write_trajectory(path, [_row(2), _row(3), _row(6)])
    lines = path.read_text().splitlines()
    two, three, six = (
        dict(zip(r.TRAJECTORY_COLUMNS, line.split(","), strict=True)) for line in lines[1:]
    )
    # Two fingers: every value of the v1 columns, and 40 empty cells after `late`.
    assert lines[1].endswith(",1" + "," * 40)
    assert two["f2y_n"] == "13.0" and two["fe2y_n"] == "23.0" and two["theta2_deg"] == "41.0"
    assert two["touching2"] == "1" and two["slipping2"] == "1" and two["applied2y_n"] == "53.0"
    assert all(two[c] == "" for c in r.OPTIONAL_COLUMNS)
    # Three: finger 3's ten columns are filled (bits as 0/1), 4 to 6 empty.
    assert [three[c] for c in r.TRAJECTORY_COLUMNS[32:42]] == [
        "14.0",
        "15.0",
        "24.0",
        "25.0",
        "32.0",
        "42.0",
        "1",
        "0",
        "54.0",
        "55.0",
    ]
    assert all(three[c] == "" for c in r.TRAJECTORY_COLUMNS[42:])
    assert six["applied6y_n"] == "61.0" and six["slipping6"] == "1" and six["theta6_deg"] == "45.0"
    with open(path, newline="") as f:
        assert len(list(csv.DictReader(f))) == 3


def test_an_empty_cell_outside_the_optional_columns_is_refused(tmp_path: Path) -> None:
    row = list(_row(3))
    row[r.TRAJECTORY_COLUMNS.index("touching2")] = None
    with pytest.raises(r.SchemaError, match="touching2"):
        r.write_trajectory(tmp_path / "t.csv", [row])

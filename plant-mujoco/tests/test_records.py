"""trajectory.csv and plant-summary.json against the Rust record types (record-schema.json)."""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path
from typing import Any

from conftest import PAPER

from grasp_mujoco import records as r
from grasp_mujoco.link import WaitMode
from grasp_mujoco.plant import MujocoPlant
from grasp_mujoco.rt import RtGrant
from grasp_mujoco.run import Outcome, Peer, RunConfig, plant_summary
from grasp_mujoco.scenario import load


def test_the_trajectory_columns_are_those_of_trajectory_row() -> None:
    assert r.check_trajectory_columns(r.load_schema()) == []
    assert len(r.TRAJECTORY_COLUMNS) == 32


class _Never:
    def is_set(self) -> bool:
        return False


def _summary(mode: str = "realtime") -> dict[str, Any]:
    s = load(PAPER)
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
        max_friction_angle_deg=[0.0, 0.0],
        max_slip_speed_m_s=[0.0, 0.0],
        max_tip_along_face_m=[0.0, 0.0],
        max_rotation_rad=0.0,
    )
    return plant_summary(cfg, o)


def test_the_plant_summary_has_the_keys_and_types_of_plant_summary() -> None:
    schema = r.load_schema()
    for mode in ("lockstep", "realtime"):
        assert r.check_plant_summary(_summary(mode), schema) == []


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

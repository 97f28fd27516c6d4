"""The plant loop's handling of refused commands (without processes)."""

from __future__ import annotations

import pytest
from conftest import TRIPOD

from grasp_mujoco import protocol as p
from grasp_mujoco import records as r
from grasp_mujoco.link import WaitMode
from grasp_mujoco.run import Peer, RunConfig, RunError, refusal_reasons
from grasp_mujoco.scenario import load


class _Never:
    def is_set(self) -> bool:
        return False


def _peer() -> Peer:
    cfg = RunConfig(scenario=load(TRIPOD), run_id="t", wait=WaitMode.BUSY_POLL)
    return Peer(cfg, _Never(), [])


def test_a_bad_command_is_counted_by_reason() -> None:
    peer = _peer()
    peer.refuse(p.NonFinite("non-finite value in field forces_n[0]"))
    peer.refuse(p.NonFinite("non-finite value in field forces_n[1]"))
    peer.refuse(p.WrongKind("wrong sample kind"))
    assert peer.refused["non_finite"] == 2 and peer.refused["wrong_kind"] == 1


@pytest.mark.parametrize(
    "error",
    [
        p.VersionMismatch("protocol version mismatch: this build speaks 2, peer sent 1"),
        p.CountMismatch("n_fingers", 2, 3),
    ],
    ids=["version", "count"],
)
def test_a_peer_of_another_version_or_finger_count_ends_the_run(
    error: p.DecodeError,
) -> None:
    peer = _peer()
    with pytest.raises(RunError, match="rejected command from the controller") as e:
        peer.refuse(error)
    assert str(error) in str(e.value)


@pytest.mark.parametrize(
    "error", [p.BadCount("n_fingers", 7), p.UnusedNotZero("forces_n", 6)], ids=["count", "unused"]
)
def test_a_malformed_command_is_counted_when_the_record_counts_it_else_ends_the_run(
    error: p.DecodeError,
) -> None:
    peer = _peer()
    if error.reason in refusal_reasons():
        peer.refuse(error)
        assert peer.refused[error.reason] == 1
    else:
        with pytest.raises(RunError, match="rejected command"):
            peer.refuse(error)


def test_the_counted_reasons_are_those_of_the_record() -> None:
    keys = r.load_schema()["plant_summary"]["keys"]["refused_commands"]["keys"]
    assert sorted([*_peer().refused, "total"]) == sorted(keys)
    assert {"non_finite", "bad_magic", "wrong_kind"} <= set(refusal_reasons())

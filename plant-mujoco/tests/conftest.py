"""Shared paths and helpers of the plant-mujoco tests."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import iceoryx2 as iox2
import pytest

PACKAGE = Path(__file__).resolve().parents[1]
ROOT = PACKAGE.parent
PAPER = ROOT / "scenarios" / "paper.toml"
ANTIPODAL = ROOT / "scenarios" / "antipodal.toml"
TRIPOD = ROOT / "scenarios" / "tripod.toml"

sys.path.insert(0, str(PACKAGE))
iox2.set_log_level(iox2.LogLevel.Error)


def bin_dir() -> Path:
    """The folder of the release binaries: $GRASP_BIN_DIR, $CARGO_TARGET_DIR/release, or the
    workspace's target/release."""
    if "GRASP_BIN_DIR" in os.environ:
        return Path(os.environ["GRASP_BIN_DIR"])
    target = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target"))
    return target / "release"


def rust_bin(name: str) -> Path:
    """A release binary of the workspace; fails with the command that builds it."""
    p = bin_dir() / name
    if not p.exists():
        pytest.fail(f"{p} is missing: run `cargo build --release --workspace` first")
    return p

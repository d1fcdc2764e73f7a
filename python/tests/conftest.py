"""Shared fixtures: the repository, the `swarm-bench` CLI the bit-for-bit tests compare with, and
small scenarios that keep the suites fast."""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[2]

SMALL_ASSEMBLY = """
task = "assemble"
episode_length = 40
[agents]
count = 4
[[objects]]
shape = "square"
size = 0.1
count = 3
"""
"""An assembly scenario small enough to step through whole episodes in a test."""

VARIABLE_ASSEMBLY = """
task = "assemble"
episode_length = 6
[agents]
count = [2, 5]
[[objects]]
shape = "square"
size = 0.1
count = [2, 3]
"""
"""Agent and object counts drawn per episode."""


def cli_path() -> Path:
    """The `swarm-bench` binary: `SWARM_BENCH_BIN`, else the workspace's release build."""
    path = Path(os.environ.get("SWARM_BENCH_BIN", REPO / "target" / "release" / "swarm-bench"))
    if not path.exists():
        pytest.skip(f"the swarm-bench CLI is not built ({path}): cargo build --release")
    return path


def cli(*args: str | os.PathLike[str]) -> str:
    """Runs the CLI from the repository root and returns its standard output."""
    out = subprocess.run(
        [str(cli_path()), *map(str, args)], cwd=REPO, capture_output=True, text=True
    )
    if out.returncode != 0:
        raise AssertionError(f"swarm-bench {' '.join(map(str, args))} failed:\n{out.stderr}")
    return out.stdout


def cli_json(*args: str | os.PathLike[str]) -> Any:
    """The CLI's JSON output."""
    return json.loads(cli(*args))


@pytest.fixture
def small() -> str:
    """The small assembly scenario's TOML."""
    return SMALL_ASSEMBLY


@pytest.fixture
def variable() -> str:
    """The variable-count scenario's TOML."""
    return VARIABLE_ASSEMBLY

"""Shared fixtures: the repository, the `recede` binary, a small drop study."""

import os
import pathlib
import shutil

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"

# 2 radii x 2 points x 2 winds x (LIDAR off + on with noise) x 2 seeds = 32 drops
# (the study of crates/recede-sim/tests/study_shards.rs).
SMALL_STUDY = """
kind = "study"
name = "shards"
seeds = [3, 4]
[points]
radii = [1.0, 0.5]
per_circle = 2
altitude = 400.0
[winds]
constant_speeds = [5.0, 15.0]
[lidar]
look_ahead = [200.0]
enabled = [false, true]
noise_std = [2.0]
"""


@pytest.fixture(scope="session")
def recede_bin():
    """The CLI the Python results are compared with: $RECEDE_BIN, or the
    workspace's target/{debug,release}/recede (`.ci/python` builds it)."""
    env = os.environ.get("RECEDE_BIN")
    candidates = [pathlib.Path(env)] if env else [ROOT / "target" / p / "recede" for p in ("debug", "release")]
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    found = shutil.which("recede")
    if found:
        return pathlib.Path(found)
    pytest.fail(
        "no recede binary: build it with `cargo build -p recede-cli` or set RECEDE_BIN "
        f"(looked at {', '.join(map(str, candidates))})"
    )


@pytest.fixture()
def small_study(tmp_path):
    p = tmp_path / "shards.toml"
    p.write_text(SMALL_STUDY)
    return p

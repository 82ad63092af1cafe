"""Fixtures: a tiny real cache made with the `carp` binary (synth -> ingest -> cache build, as
scripts/demo.sh does), built once per test session.

The binary is $CARP_BIN, else $CARGO_TARGET_DIR/{debug,release}/carp, else target/...;
scripts/test.sh builds it and sets CARP_BIN.
"""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
LOGS = 5  # log ordinals 0..4: ordinal 3 is the validation log (every 4th)


def carp_bin():
    env = os.environ.get("CARP_BIN")
    if env:
        return Path(env)
    roots = [Path(os.environ["CARGO_TARGET_DIR"])] if os.environ.get("CARGO_TARGET_DIR") else []
    roots.append(REPO / "target")
    for root in roots:
        for profile in ("debug", "release"):
            p = root / profile / "carp"
            if p.exists():
                return p
    pytest.fail("no carp binary: build it (cargo build -p carp-tools) or set CARP_BIN")


def run_carp(*args, check=True):
    """Runs the carp CLI; returns the CompletedProcess (text)."""
    r = subprocess.run([str(carp_bin()), *map(str, args)], capture_output=True, text=True)
    if check and r.returncode != 0:
        raise AssertionError(f"carp {' '.join(map(str, args))} failed:\n{r.stdout}\n{r.stderr}")
    return r


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("carp")
    cfg = REPO / "configs" / "cache" / "default.yaml"
    run_carp("synth", "--out", root / "synth", "--logs", LOGS, "--minutes", "1.5", "--seed", "3")
    run_carp(
        "ingest", "--data", root / "synth" / "data", "--maps", root / "synth" / "maps",
        "--out", root / "cache", "--config", cfg,
    )
    run_carp(
        "cache", "build", "--index", root / "cache" / "index.arrow", "--config", cfg,
        "--out", root / "cache", "--shard-size", "16",
    )
    return root / "cache"


@pytest.fixture
def cache_copy(cache_dir, tmp_path):
    """A private copy of the cache that a test may damage."""
    dst = tmp_path / "cache"
    shutil.copytree(cache_dir, dst)
    return dst

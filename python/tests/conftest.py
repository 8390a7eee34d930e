"""Shared data for the Python tests: the CLI binary (``NAVCAL_BIN``, set by scripts/test.sh;
else target/debug/navcal of this workspace) and one simulated data set (``navcal simulate``,
the paper's setup, seeded by its scenario)."""

import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]


def navcal_bin():
    b = os.environ.get("NAVCAL_BIN")
    if b:
        return b
    for profile in ("debug", "release"):
        p = ROOT / "target" / profile / "navcal"
        if p.exists():
            return str(p)
    pytest.fail("no navcal binary: build it (cargo build) or set NAVCAL_BIN")


def run_cli(*args, check=True):
    return subprocess.run(
        [navcal_bin(), *map(str, args)], capture_output=True, text=True, check=check
    )


@pytest.fixture(scope="session")
def sim(tmp_path_factory):
    d = tmp_path_factory.mktemp("sim")
    run_cli("simulate", "--out", d)
    return d

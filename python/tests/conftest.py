"""Shared data for the Python tests: the CLI binary (``NAVCAL_BIN``, set by scripts/test.sh;
else debug/navcal in this workspace's cargo target directory, as ``cargo metadata`` gives it)
and one simulated data set (``navcal simulate``, the paper's setup, seeded by its scenario)."""

import functools
import json
import math
import os
import pathlib
import subprocess

import numpy as np
import pyarrow as pa
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]

# The Python results equal the CLI's on the same data to this (relative).
REL = 1e-12
# A pass map-reduced over batches sums each batch and then the batches, the CLI the rows in
# one sequence: the estimates agree to rounding, REL relative, or EST_ABS absolute for
# values near zero (the polynomial's higher terms, ~1e-7 rad, move by ~1e-16 rad: the
# rounding of the solver's last step), the tolerance of test_spark.py's comparison too.
EST_ABS = 1e-15


def target_dir():
    """Cargo's target directory (CARGO_TARGET_DIR or a cargo config may move it): cargo says."""
    try:
        meta = subprocess.run(
            ["cargo", "metadata", "--format-version", "1", "--no-deps"],
            cwd=ROOT, capture_output=True, text=True, check=True,
        )
        return pathlib.Path(json.loads(meta.stdout)["target_directory"])
    except (OSError, subprocess.CalledProcessError, ValueError, KeyError):
        return ROOT / "target"


def navcal_bin():
    b = os.environ.get("NAVCAL_BIN")
    if b:
        return b
    for profile in ("debug", "release"):
        p = target_dir() / profile / "navcal"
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


def assert_same_numbers(a, b, path="", skip=("obs_file",)):
    """Every number of JSON value ``a`` equals ``b``'s to REL relative; everything else
    equal; keys in ``skip`` are not compared."""
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))}"
        for k in a:
            if k not in skip:
                assert_same_numbers(a[k], b[k], f"{path}.{k}", skip)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same_numbers(x, y, f"{path}[{i}]", skip)
    elif isinstance(a, float) or isinstance(b, float):
        assert math.isclose(a, b, rel_tol=REL, abs_tol=0.0), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def batches_by_image(df, pieces):
    """``[(RecordBatch, first_row)]``: the rows of ``df`` in ``pieces`` batches of whole
    images (consecutive image ranges), each with the number of its first row."""
    images = np.array_split(df["image"].unique(), pieces)
    out = []
    for ids in images:
        sub = df[df["image"].isin(ids)]
        out.append((pa.RecordBatch.from_pandas(sub, preserve_index=False), int(sub.index[0])))
    return out


def map_reduce(acc, batches):
    """A calibration by hand, each pass a map (one fold per batch into an empty copy of the
    pass) and a reduce (merge), every stage of the scheme to its solver's stop, as a Dask or
    Ray user would write it. Returns the last accumulator, the iterations of each stage and
    the passes run."""
    iterations, passes = [], 0
    for stage in acc.stages:
        if stage != acc.stage:
            acc = acc.next_stage(stage)
        while not acc.converged:
            assert acc.iteration < acc.max_iterations, f"stage {stage} did not converge"
            parts = [acc.empty().fold(b, first_row=r) for b, r in batches]
            acc = functools.reduce(lambda a, b: a.merge(b), parts).step()
            passes += 1
        iterations.append(acc.iteration)
    return acc, iterations, passes


def assert_same_estimates(names, got, want):
    """Parameter vectors equal to REL relative (EST_ABS absolute near zero)."""
    assert len(got) == len(want) == len(names)
    for name, a, b in zip(names, got, want):
        assert abs(a - b) <= max(REL * abs(b), EST_ABS), f"{name}: {a!r} != {b!r}"

"""navcal.Accumulator as a Dask/Ray/Spark user drives it: a hand-written map-reduce over
batches (fold, merge, step, repeat) with a robust loss and the per-image attitude term ends
where ``navcal calibrate`` does (same iterations per stage, same estimates to rounding);
an accumulator carrying robust state round-trips through bytes and pickle exactly; and the
attitude term's partitioning rule is checked, naming the image, instead of answered wrongly."""

import json
import pickle

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest

import navcal
from conftest import assert_same_estimates, batches_by_image, map_reduce, run_cli

CASES = {
    "huber": (["--robust", "huber"], dict(robust="huber")),
    "attitude": (["--attitude-sigma-arcsec", "3"], dict(attitude_sigma_arcsec=3.0)),
    "huber+attitude": (
        ["--robust", "huber", "--attitude-sigma-arcsec", "3"],
        dict(robust="huber", attitude_sigma_arcsec=3.0),
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_map_reduce_over_batches_equals_cli(sim, tmp_path, case):
    flags, kw = CASES[case]
    out = tmp_path / "cli.json"
    run_cli("calibrate", "--camera", sim / "camera.toml", "--obs", sim / "obs.csv",
            "--out", out, "--threads", "1", *flags)
    cli = navcal.Calibration.read(out)
    doc = json.loads(out.read_text())
    batches = batches_by_image(pd.read_csv(sim / "obs.csv"), 3)
    acc, iterations, passes = map_reduce(navcal.Accumulator(sim / "camera.toml", **kw), batches)
    # The same solver: the same iterations in each stage, and under a robust loss two passes
    # an iteration (the scale at the new point, then the normals weighted by it) plus each
    # stage's first scale pass.
    assert iterations == [s["summary"]["iterations"] for s in doc["stages"]]
    per_iteration = 2 if "robust" in kw else 1
    assert passes == sum(per_iteration * i + (per_iteration - 1) for i in iterations)
    assert acc.parameters == cli.parameters
    assert_same_estimates(acc.parameters, acc.x, cli.x)
    if "robust" in kw:
        assert acc.robust_sigma > 0
    else:
        assert acc.robust_sigma is None


def test_robust_state_round_trips_through_bytes_and_pickle(sim):
    batches = batches_by_image(pd.read_csv(sim / "obs.csv"), 3)
    acc = navcal.Accumulator(sim / "camera.toml", robust="huber", attitude_sigma_arcsec=3.0)
    assert acc.pass_kind == "scale" and acc.robust_sigma is None
    with pytest.raises(navcal.ConfigError, match="scale pass, which has no step"):
        acc.empty().fold(batches[0][0]).solve()
    parts = [acc.empty().fold(b, first_row=r) for b, r in batches]
    normals = parts[0].merge(parts[1]).merge(parts[2]).step()
    assert normals.pass_kind == "normals" and normals.robust_sigma > 0
    # Half-way through a normals pass: two batches folded, the third still to come.
    (b0, r0), (b1, r1), (b2, r2) = batches
    half = normals.empty().fold(b0, first_row=r0).fold(b1, first_row=r1)
    # The pass finished without any serialisation in between.
    want = normals.empty().fold(b0, first_row=r0).fold(b1, first_row=r1).fold(b2, first_row=r2)
    want = want.step()
    assert want.pass_kind == "scale" and want.iteration == 1
    for back in (pickle.loads(pickle.dumps(half)), navcal.Accumulator.from_bytes(half.to_bytes())):
        assert back.to_bytes() == half.to_bytes()
        assert back.robust_sigma == half.robust_sigma and back.rows == half.rows
        np.testing.assert_array_equal(back.normal_matrix(), half.normal_matrix())
        # It finishes the pass as the original does, to the bit, and it remembers the
        # images it saw.
        got = back.fold(b2, first_row=r2).step()
        np.testing.assert_array_equal(got.x, want.x)
        assert got.to_bytes() == want.to_bytes()
        with pytest.raises(navcal.InputError, match=f"image {int(b2.column('image')[0])} "):
            back.fold(b2, first_row=r2)
    with pytest.raises(navcal.InputError, match="not a navcal accumulator"):
        navcal.Accumulator.from_bytes(b"{}")


def _split_image(df):
    """Two batches of the rows, cut inside an image: ``(first, second, image)``."""
    counts = df.groupby("image", sort=False).size()
    image = int(counts[counts >= 2].index[len(counts) // 2])
    rows = df.index[df["image"] == image]
    cut = int(rows[0]) + 1
    batch = lambda d: pa.RecordBatch.from_pandas(d, preserve_index=False)
    return batch(df.iloc[:cut]), batch(df.iloc[cut:]), image


def test_attitude_term_refuses_an_image_split_between_batches(sim):
    df = pd.read_csv(sim / "obs.csv")
    first, second, image = _split_image(df)
    acc = navcal.Accumulator(sim / "camera.toml", attitude_sigma_arcsec=3.0)
    a = acc.empty().fold(first)
    b = acc.empty().fold(second, first_row=first.num_rows)
    with pytest.raises(navcal.InputError) as e:
        a.merge(b)
    assert str(e.value).startswith(f"merge: image {image} was folded into both accumulators; ")
    assert "every row of an image in one batch" in str(e.value)
    with pytest.raises(navcal.InputError) as e:
        acc.empty().fold(first).fold(second, first_row=first.num_rows)
    assert str(e.value).startswith(
        f"<pyarrow RecordBatch>: image {image} has rows in this batch and in a batch folded "
        "before into this accumulator; "
    )
    # Without the attitude term rows of an image may be anywhere: the same cut folds and
    # merges to the one fold of every row.
    plain = navcal.Accumulator(sim / "camera.toml")
    whole = plain.empty().fold(df)
    split = plain.empty().fold(first).merge(plain.empty().fold(second, first_row=first.num_rows))
    assert split.rows == whole.rows == 2 * len(df)
    np.testing.assert_allclose(split.normal_matrix(), whole.normal_matrix(), rtol=1e-12, atol=0)

"""Parameters that drift (docs/spec.md §15) from Python, against the CLI on the same data: a
small drifting scenario of ``navcal simulate`` (400 images, one a minute: 4.4 orbits; the
optics 20 ± 10 °C once per orbit, the focal length 200 µm/K, a once-per-orbit mounting
term), whose camera file has the ``[dependence]`` that describes the drift. ``calibrate``
from every kind of input equals the CLI's JSON (coefficients included) to 1e-12 relative;
``Calibration.los`` at ``t``/``temp_c`` equals ``navcal los --t/--temp-c`` and the pixels
file's columns; rows without the condition a dependence needs raise the CLI's message; the
accumulator map-reduces the time-varying calibration to the CLI's estimates."""

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv
import pytest

import navcal
from conftest import REL, assert_same_numbers, batches_by_image, map_reduce, run_cli
from test_spark import spark  # noqa: F401 (the local Spark session fixture)

SCENARIO = """
images = 400

[check]
images = 20

[drift]
image_interval_s = 60.0
orbit_period_s = 5400.0
temp_mean_c = 20.0
temp_amplitude_k = 10.0
focal_um_per_k = 200.0
mounting_amplitude_arcsec = [20.0, 15.0, 10.0]
mounting_phase_deg = [30.0, -60.0, 120.0]
"""
# The dependence has `f`, which the polynomial model lacks: the strict model's.
MODEL = "strict"


@pytest.fixture(scope="module")
def drift(tmp_path_factory):
    d = tmp_path_factory.mktemp("drift")
    (d / "scenario.toml").write_text(SCENARIO)
    run_cli("simulate", d / "scenario.toml", "--out", d / "sim")
    out = d / "cli.json"
    run_cli("calibrate", "--camera", d / "sim" / "camera.toml", "--obs", d / "sim" / "obs.csv",
            "--model", MODEL, "--out", out, "--threads", "1")
    return d


def test_the_scenario_drifts(drift):
    df = pd.read_csv(drift / "sim" / "obs.csv")
    assert {"t", "temp_c"} <= set(df.columns)
    assert len(df) <= 20_000
    assert df["temp_c"].min() < 11 and df["temp_c"].max() > 29
    assert "[dependence]" in (drift / "sim" / "camera.toml").read_text()


@pytest.mark.parametrize("kind", ["path", "dataframe", "dict", "pyarrow_table", "arrow_file",
                                  "camera_dict"])
def test_time_varying_calibrate_equals_cli(drift, tmp_path, kind):
    cli = json.loads((drift / "cli.json").read_text())
    csv = drift / "sim" / "obs.csv"
    camera = drift / "sim" / "camera.toml"
    if kind == "path":
        obs = csv
    elif kind == "dict":
        obs = {c: v.to_numpy() for c, v in pd.read_csv(csv).items()}
    elif kind == "pyarrow_table":
        obs = pacsv.read_csv(csv)
    elif kind == "arrow_file":
        obs = tmp_path / "obs.arrow"
        run_cli("convert", csv, obs)
    else:
        obs = pd.read_csv(csv)
    if kind == "camera_dict":
        tomllib = pytest.importorskip("tomllib", reason="tomllib is Python >= 3.11")
        camera = tomllib.loads(camera.read_text())
    cal = navcal.calibrate(obs, camera, model=MODEL, threads=1)
    doc = json.loads(cal.to_json())
    assert_same_numbers(doc, cli, skip=("obs_file",) if kind != "path" else ())
    names = [c["name"] for c in cal.dependence["coefficients"]]
    assert names == ["pitch.cos1", "pitch.sin1", "roll.cos1", "roll.sin1", "yaw.cos1",
                     "yaw.sin1", "f.temp1"]
    # The parameter vector ends with the coefficients, as the JSON has them.
    assert cal.parameters[-len(names):] == names
    np.testing.assert_array_equal(cal.x[-len(names):],
                                  [c["value"] for c in cal.dependence["coefficients"]])


def _cli_los(calib, pixels, *flags):
    lines = run_cli("los", "--calib", calib, "--pixels", pixels, *flags).stdout.splitlines()
    assert lines[0] == "s,l,x,y,z"
    return np.array([[float(v) for v in line.split(",")[2:]] for line in lines[1:]])


def test_los_at_t_and_temp_c_equals_cli(drift, tmp_path):
    calib = drift / "cli.json"
    cal = navcal.Calibration.read(calib)
    rng = np.random.default_rng(15)
    n = 40
    s, l = rng.uniform(0, 511, n), rng.uniform(0, 511, n)
    t, temp = rng.uniform(0, 24_000, n), rng.uniform(10, 30, n)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    f = lambda v: repr(float(v))
    # One condition for every row: `--t`, `--temp-c`.
    pix = tmp_path / "pix.csv"
    pix.write_text("s,l\n" + "".join(f"{f(a)},{f(b)}\n" for a, b in zip(s, l)))
    cli = _cli_los(calib, pix, "--t", "1234.5", "--temp-c", "27.25")
    py = cal.los(s, l, t=1234.5, temp_c=27.25)
    np.testing.assert_allclose(py, cli, rtol=REL, atol=0)
    # The drift moves the lines of sight: another time gives others (by arcseconds).
    other = cal.los(s, l, t=1234.5 + 2700.0, temp_c=27.25)
    moved = np.degrees(np.arccos(np.clip((other * py).sum(axis=1), -1, 1))) * 3600
    assert moved.min() > 1.0
    # Each row its own: the pixels file's columns, in both frames.
    pix.write_text("s,l,q0,q1,q2,q3,t,temp_c\n" + "".join(
        ",".join(f(v) for v in (a, b, *qq, tt, cc)) + "\n"
        for a, b, qq, tt, cc in zip(s, l, q, t, temp)))
    np.testing.assert_allclose(cal.los(s, l, t=t, temp_c=temp), _cli_los(calib, pix),
                               rtol=REL, atol=0)
    np.testing.assert_allclose(cal.los(s, l, frame="inertial", q=q, t=t, temp_c=temp),
                               _cli_los(calib, pix, "--frame", "inertial"), rtol=REL, atol=0)
    # A condition the dependence needs, given neither way: the CLI's reason.
    pix.write_text("s,l\n1.5,2.5\n")
    r = run_cli("los", "--calib", calib, "--pixels", pix, "--temp-c", "20", check=False)
    assert r.returncode != 0
    with pytest.raises(navcal.InputError) as e:
        cal.los([1.5], [2.5], temp_c=20.0)
    reason = "the row has no `t`, which the dependence of `pitch` needs (docs/spec.md §15)"
    assert reason in r.stderr
    assert str(e.value).startswith(f"row 0: {reason}: give los the t= ")
    with pytest.raises(navcal.InputError, match="t has 2 values, s 1"):
        cal.los([1.5], [2.5], t=[1.0, 2.0], temp_c=20.0)


def test_rows_without_the_condition_raise_the_clis_message(drift, tmp_path):
    df = pd.read_csv(drift / "sim" / "obs.csv").drop(columns=["t"])
    bad = tmp_path / "no_t.csv"
    df.to_csv(bad, index=False)
    camera = drift / "sim" / "camera.toml"
    r = run_cli("calibrate", "--camera", camera, "--obs", bad, "--model", MODEL,
                "--out", tmp_path / "x.json", check=False)
    assert r.returncode != 0
    reason = "line 2: the row has no `t`, which the dependence of `pitch` needs (docs/spec.md §15)"
    with pytest.raises(navcal.InputError) as e:
        navcal.calibrate(str(bad), camera, model=MODEL)
    assert str(e.value) == f"calibrating from {bad}: {reason}"
    assert str(e.value) in r.stderr
    with pytest.raises(navcal.InputError) as e:
        navcal.calibrate(df, camera, model=MODEL)
    assert str(e.value) == f"calibrating from <DataFrame>: {reason}"
    # The accumulator checks each batch it folds, naming the batch's own row.
    acc = navcal.Accumulator(camera, model=MODEL)
    batch = pa.RecordBatch.from_pandas(df.iloc[100:200], preserve_index=False)
    with pytest.raises(navcal.InputError) as e:
        acc.fold(batch, first_row=100)
    assert str(e.value) == (
        "calibrating from <pyarrow RecordBatch>: line 102: the row has no `t`, which the "
        "dependence of `pitch` needs (docs/spec.md §15)"
    )


def _formal_sd(df, camera):
    """Each estimated parameter's formal σ (internal units) from a calibration of ``df``."""
    sd = {}
    cal = navcal.calibrate(df, camera, model=MODEL, threads=1)
    for _stage, (names, cov) in cal.covariances.items():
        sd.update({n: np.sqrt(cov[i, i]) for i, n in enumerate(names)})
    return sd


def _assert_within_sigma(names, got, want, sd, k):
    for name, a, b in zip(names, got, want):
        if name in sd:
            assert abs(a - b) <= k * sd[name], f"{name}: {a!r} != {b!r}"
        else:
            assert a == b, f"{name} is fixed: {a!r} != {b!r}"


def test_accumulator_with_a_dependence_equals_cli(drift):
    cli = navcal.Calibration.read(drift / "cli.json")
    doc = json.loads((drift / "cli.json").read_text())
    df = pd.read_csv(drift / "sim" / "obs.csv")
    start = navcal.Accumulator(drift / "sim" / "camera.toml", model=MODEL)
    assert start.parameters == cli.parameters
    # Stepwise frees the orbit terms with the mounting, `f.temp1` with the internal model.
    assert "pitch.cos1" in start.free_parameters and "f.temp1" not in start.free_parameters
    assert "f.temp1" in start.next_stage("internal").free_parameters
    # One batch: the rows summed in the CLI's order (a dependence turns off its specialised
    # folds), so every pass and the result are the CLI's to the bit.
    one, iterations, _ = map_reduce(start, batches_by_image(df, 1))
    assert iterations == [s["summary"]["iterations"] for s in doc["stages"]]
    np.testing.assert_array_equal(one.x, cli.x)
    # Four batches: the same iterations, the sums rounded in another order. Both stages stop
    # on the cost-stall rule with scaled steps of ~1e-6 (the drift terms make the normal
    # matrix ill-conditioned), so rounding moves the stopping point by up to ~1e-10 of each
    # formal σ (measured 1.1e-10): compared to 1e-8 σ.
    four, iterations, _ = map_reduce(start, batches_by_image(df, 4))
    assert iterations == [s["summary"]["iterations"] for s in doc["stages"]]
    sd = _formal_sd(df, drift / "sim" / "camera.toml")
    _assert_within_sigma(four.parameters, four.x, cli.x, sd, 1e-8)


def test_spark_with_a_dependence_equals_cli(spark, drift):
    """navcal.spark reads the `t`/`temp_c` columns too (the rows in file order, images
    across partitions), to the same 1e-8 σ as the accumulator's four batches."""
    cli = navcal.Calibration.read(drift / "cli.json")
    doc = json.loads((drift / "cli.json").read_text())
    pdf = pd.read_csv(drift / "sim" / "obs.csv")
    df = spark.createDataFrame(pdf).repartition(3).localCheckpoint()
    cal = navcal.spark.calibrate(df, drift / "sim" / "camera.toml", model=MODEL)
    assert [s["summary"]["iterations"] for s in json.loads(cal.to_json())["stages"]] == [
        s["summary"]["iterations"] for s in doc["stages"]]
    assert [c["name"] for c in cal.dependence["coefficients"]] == cal.parameters[-7:]
    sd = _formal_sd(pdf, drift / "sim" / "camera.toml")
    _assert_within_sigma(cal.parameters, cal.x, cli.x, sd, 1e-8)
    # Without the columns, the partition's row is named as the CLI names a file's.
    with pytest.raises(navcal.InputError, match=r"the row has no `t`, which the dependence"):
        navcal.spark.calibrate(df.drop("t"), drift / "sim" / "camera.toml", model=MODEL)

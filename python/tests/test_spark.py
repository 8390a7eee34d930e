"""navcal.spark against the single-process CLI on the same rows: the same JSON to
1e-10 relative — plain, per-image attitude term, robust loss — on a local Spark
(``local[2,2]``: two cores, a failed task tried twice); the attitude term's partition check
raises instead of answering wrongly; a task that fails once is retried and the result is
unchanged. Skipped by name, with the reason, where there is no Java (scripts/test.sh lists
skipped tests; with NAVCAL_REQUIRE_PYTHON=1, as on CI, a missing Java fails instead)."""

import json
import math
import os
import re
import shutil
import sys

import pandas as pd
import pytest

import navcal
import navcal.spark
from conftest import run_cli

REL = 1e-10


def _java_or_skip():
    if shutil.which("java") is None and not os.environ.get("JAVA_HOME"):
        if os.environ.get("NAVCAL_REQUIRE_PYTHON") == "1":
            pytest.fail("the Spark tests need Java (java on PATH or JAVA_HOME), and NAVCAL_REQUIRE_PYTHON=1")
        pytest.skip("no Java (java on PATH or JAVA_HOME): the Spark tests need a JVM")
    pytest.importorskip("pyspark", reason="pyspark is not installed")


@pytest.fixture(scope="module")
def spark():
    _java_or_skip()
    from pyspark.sql import SparkSession

    # The Python workers must be this interpreter (it has navcal, pyarrow and numpy).
    os.environ["PYSPARK_PYTHON"] = sys.executable
    os.environ["PYSPARK_DRIVER_PYTHON"] = sys.executable
    session = (
        SparkSession.builder.master("local[2,2]")
        .appName("navcal-tests")
        .config("spark.ui.enabled", "false")
        .config("spark.sql.shuffle.partitions", "2")
        .config("spark.sql.execution.arrow.pyspark.enabled", "true")
        .getOrCreate()
    )
    session.sparkContext.setLogLevel("ERROR")
    yield session
    session.stop()


# Spark merges each pass's sums in another order than the CLI's one thread, so the numbers
# agree to rounding: 1e-10 relative, or 1e-15 absolute for values near zero (the polynomial's
# constant terms, ~1e-6 rad, move by ~1e-16). The iteration log's scaled steps (`history`)
# are rounding noise once below the solver's tolerance 1e-9, so they are compared to 1e-9
# absolute. `navcal calibrate --threads 2` against `--threads 1` meets the same comparison
# (test_spark_tolerance_is_the_clis_own).
ABS = 1e-15
STEP_ABS = 1e-9
# What comes from the inverse of the normal matrix amplifies that rounding by its condition
# number (~3e5 here): the formal σ, covariances, eigenvalues and condition numbers are
# compared to 1e-8 relative, correlations to 1e-12 absolute, and the list of the
# largest correlations as pairs (two of equal size may swap places).
DIAG_REL = 1e-8
CORR_ABS = 1e-12


def assert_close(a, b, path="", skip=("obs_file",), step_abs=STEP_ABS):
    if path.endswith(".top_correlations"):
        pairs = lambda t: {(c["a"], c["b"]): c["correlation"] for c in t}
        a, b = pairs(a), pairs(b)
    if isinstance(a, dict):
        assert set(a) == set(b), f"{path}: keys {sorted(set(a) ^ set(b))}"
        for k in a:
            if k not in skip:
                assert_close(a[k], b[k], f"{path}.{k}", skip, step_abs)
    elif isinstance(a, list):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f"{path}[{i}]", skip, step_abs)
    elif isinstance(a, float) or isinstance(b, float):
        rel, tol = REL, ABS
        if ".history[" in path and path.endswith(".step"):
            tol = step_abs
        elif ".diagnostics." in path or path.startswith(".formal"):
            rel = DIAG_REL
        elif ".correlation" in path or ".top_correlations" in path:
            tol = CORR_ABS
        assert math.isclose(a, b, rel_tol=rel, abs_tol=tol), f"{path}: {a!r} != {b!r}"
    elif isinstance(a, str) and ".termination" in path:
        # The termination's text quotes the last scaled step and the predicted decrease
        # (noise, as in `history`).
        mask = lambda t: re.sub(
            r"decrease of [0-9.e+-]+", "decrease of _",
            re.sub(r"scaled step [0-9.e+-]+", "scaled step _", t),
        )
        assert mask(a) == mask(b), f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def cli_json(sim, tmp_path, *flags, threads=1):
    out = tmp_path / f"cli-{threads}.json"
    run_cli(
        "calibrate", "--camera", sim / "camera.toml", "--obs", sim / "obs.csv",
        "--out", out, "--threads", threads, *flags,
    )
    return json.loads(out.read_text())


def by_image(spark, sim, parts=2):
    """The observations in ``parts`` partitions, each a contiguous run of whole images in
    file order (the file is sorted by image), so rows are numbered as the file's lines."""
    pdf = pd.read_csv(sim / "obs.csv")
    pdf["_row"] = range(len(pdf))
    df = spark.createDataFrame(pdf).repartitionByRange(parts, "image")
    # A range partitioning samples again each time the plan runs: persisted, every pass
    # sees the same partitions.
    return df.sortWithinPartitions("_row").localCheckpoint()


def in_file_order(spark, sim):
    """The rows in file order, split into the default number of slices (images may span
    two partitions)."""
    return spark.createDataFrame(pd.read_csv(sim / "obs.csv"))


def test_spark_tolerance_is_the_clis_own(sim, tmp_path):
    one = cli_json(sim, tmp_path)
    two = cli_json(sim, tmp_path, threads=2)
    assert_close(two, one)


def test_spark_plain_equals_cli(spark, sim, tmp_path):
    cli = cli_json(sim, tmp_path)
    df = in_file_order(spark, sim)
    assert df.rdd.getNumPartitions() >= 2
    cal = navcal.spark.calibrate(df, sim / "camera.toml")
    assert_close(json.loads(cal.to_json()), cli)
    # Every pass of the scheme plus the screening's two is one job.
    iterations = sum(s["summary"]["iterations"] for s in cli["stages"])
    assert cal.passes >= iterations + 2


def test_spark_attitude_term_equals_cli(spark, sim, tmp_path):
    cli = cli_json(sim, tmp_path, "--attitude-sigma-arcsec", "3")
    cal = navcal.spark.calibrate(by_image(spark, sim), sim / "camera.toml", attitude_sigma_arcsec=3.0)
    assert_close(json.loads(cal.to_json()), cli)


def test_spark_robust_equals_cli(spark, sim, tmp_path):
    cli = cli_json(sim, tmp_path, "--robust", "cauchy", "--robust-k", "3")
    cal = navcal.spark.calibrate(in_file_order(spark, sim), sim / "camera.toml", robust="cauchy", robust_k=3.0)
    doc = json.loads(cal.to_json())
    assert_close(doc, cli)
    assert doc["options"]["robust"] == "cauchy"


def test_spark_attitude_and_robust_equal_cli(spark, sim, tmp_path):
    cli = cli_json(sim, tmp_path, "--attitude-sigma-arcsec", "3", "--robust", "huber")
    cal = navcal.spark.calibrate(
        by_image(spark, sim, parts=3), sim / "camera.toml", attitude_sigma_arcsec=3.0, robust="huber"
    )
    assert_close(json.loads(cal.to_json()), cli)


def test_spark_partitions_changing_between_passes_raise(spark, sim):
    from pyspark.sql import functions as F

    # Rows sent to partitions by a fresh random number each time the plan runs (F.rand()
    # would not do: Spark fixes its seed when the column is made).
    coin = F.udf(lambda: int.from_bytes(os.urandom(1), "little"), "int").asNondeterministic()
    df = in_file_order(spark, sim).withColumn("coin", coin()).repartition(2, "coin")
    with pytest.raises(navcal.InputError, match=r"partitions changed between two passes"):
        navcal.spark.calibrate(df, sim / "camera.toml")


def test_spark_image_in_two_partitions_raises(spark, sim):
    # Round-robin rows: almost every image is in both partitions.
    df = in_file_order(spark, sim).repartition(2)
    with pytest.raises(navcal.InputError, match=r'image \d+ has rows in partitions .*repartition\("image"\)'):
        navcal.spark.calibrate(df, sim / "camera.toml", attitude_sigma_arcsec=3.0)


def test_spark_task_failing_once_is_retried_with_the_same_result(spark, sim, tmp_path):
    df = in_file_order(spark, sim)
    clean = navcal.spark.calibrate(df, sim / "camera.toml")
    marker = tmp_path / "failed-once"

    def fail_once(ctx):
        # The first task run on partition 1 fails at its first attempt; the retry succeeds.
        if ctx.partitionId() == 1 and ctx.attemptNumber() == 0 and not marker.exists():
            marker.write_text("x")
            raise RuntimeError("injected executor failure")

    retried = navcal.spark.calibrate(df, sim / "camera.toml", _task_hook=fail_once)
    assert marker.exists(), "the hook never failed a task"
    assert retried.to_json() == clean.to_json()


def test_spark_bad_row_names_partition_and_line(spark, sim):
    pdf = pd.read_csv(sim / "obs.csv")
    pdf.loc[3000, "s"] = float("nan")
    df = spark.createDataFrame(pdf)
    with pytest.raises(navcal.InputError, match=r"partition 1:3002:6 \(column `s`\)"):
        navcal.spark.calibrate(df, sim / "camera.toml")


# Spark with per-row σ, skipped bad rows and attitude corrections, each against the CLI.


def test_spark_row_sigmas_equal_cli(spark, sim, tmp_path):
    import numpy as np

    pdf = pd.read_csv(sim / "obs.csv")
    rng = np.random.default_rng(14)
    pdf["sigma_s"] = rng.uniform(0.2, 0.5, len(pdf))
    pdf["sigma_l"] = rng.uniform(0.2, 0.5, len(pdf))
    obs = tmp_path / "obs-sigma.csv"
    pdf.to_csv(obs, index=False, float_format="%.17g")
    out = tmp_path / "cli.json"
    run_cli("calibrate", "--camera", sim / "camera.toml", "--obs", obs, "--out", out,
            "--threads", "1", "--centroid-sigma-from-file")
    cli = json.loads(out.read_text())
    assert cli["options"]["centroid_sigma_from_file"] is True
    cal = navcal.spark.calibrate(spark.createDataFrame(pd.read_csv(obs)), sim / "camera.toml",
                                 centroid_sigma_from_file=True)
    # Weights spread over 0.2–0.5 px make the external stage's scaled steps more sensitive to
    # the order of the sums: the CLI's own --threads 2 moves its second step by 1.0e-9
    # (measured), so the iteration log's steps are compared to 1e-8 here.
    assert_close(json.loads(cal.to_json()), cli, step_abs=1e-8)
    # A row without its σ (and no centroid_sigma_px to fall back on) is the CLI's error.
    pdf.loc[2500, "sigma_s"] = float("nan")
    with pytest.raises(navcal.NavcalError, match=r"2502.*no sigma_s, sigma_l"):
        navcal.spark.calibrate(spark.createDataFrame(pdf), sim / "camera.toml",
                               centroid_sigma_from_file=True)


def test_spark_skip_bad_rows_equals_cli(spark, sim, tmp_path):
    pdf = pd.read_csv(sim / "obs.csv")
    # Bad the same way in a file and in a DataFrame: off the detector, not a unit quaternion.
    pdf.loc[10, "s"] = 9999.0
    pdf.loc[2900, "q0"] = 2.0
    pdf.loc[4100, "l"] = -50.0
    obs = tmp_path / "obs-bad.csv"
    pdf.to_csv(obs, index=False, float_format="%.17g")
    out = tmp_path / "cli.json"
    r = run_cli("calibrate", "--camera", sim / "camera.toml", "--obs", obs, "--out", out,
                "--threads", "1", "--skip-bad-rows")
    cli = json.loads(out.read_text())
    assert cli["input"]["skipped_rows"] == 3
    df = spark.createDataFrame(pd.read_csv(obs))
    assert df.rdd.getNumPartitions() >= 2
    with pytest.warns(UserWarning, match="navcal: skipped 3 bad rows") as w:
        cal = navcal.spark.calibrate(df, sim / "camera.toml", skip_bad_rows=True,
                                     origin=str(obs))
    assert_close(json.loads(cal.to_json()), cli)
    # The CLI's stderr report, line for line (partition names aside).
    ours = [m for m in w if str(m.message).startswith("navcal: skipped")]
    report = str(ours[0].message).splitlines()
    cli_lines = [l for l in r.stderr.splitlines() if "skipped" in l or f"{obs}:" in l]
    assert report[0] == cli_lines[0].replace(str(obs), str(obs))
    for got, want in zip(report[1:], cli_lines[1:]):
        assert got.split(": ", 1)[1] == want.split(": ", 1)[1], (got, want)
    assert len(report) == 4
    # Not fatal: without skip_bad_rows a bad row is the error (of whichever partition
    # fails first).
    with pytest.raises(navcal.InputError,
                       match=r"partition \d+:(12:6 \(column `s`\)|2902:2 \(column `q0`\)|4102:7 \(column `l`\))"):
        navcal.spark.calibrate(df, sim / "camera.toml")


def test_spark_attitude_out_equals_cli(spark, sim, tmp_path):
    cli_att = tmp_path / "cli-att.csv"
    cli = cli_json(sim, tmp_path, "--attitude-sigma-arcsec", "3", "--attitude-out", cli_att)
    out = tmp_path / "spark-att.csv"
    cal = navcal.spark.calibrate(by_image(spark, sim, parts=3), sim / "camera.toml",
                                 attitude_sigma_arcsec=3.0, attitude_out=out)
    assert_close(json.loads(cal.to_json()), cli)
    a, b = pd.read_csv(out), pd.read_csv(cli_att)
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b) == cli["input"]["images"]
    assert (a["image"] == b["image"]).all() and (a["rows"] == b["rows"]).all()
    # The corrections are a few arcsec with σ ~1″: to the solution's rounding (1e-10
    # relative in the parameters, through H_ll⁻¹).
    for c in a.columns[1:-1]:
        for x, y in zip(a[c], b[c]):
            assert math.isclose(x, y, rel_tol=1e-8, abs_tol=1e-9), (c, x, y)
    # Collected on the driver: the same numbers as the file.
    for c in a.columns:
        assert list(cal.attitudes[c]) == list(a[c]), c
    with pytest.raises(navcal.ConfigError, match="attitude_sigma_arcsec"):
        navcal.spark.calibrate(by_image(spark, sim), sim / "camera.toml", attitude_out=out)

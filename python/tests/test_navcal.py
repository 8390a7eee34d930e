"""The Python package against the CLI on the same data: same calibration JSON to
1e-12 relative for every kind of observation input, the same error messages, round trips,
and the streaming accumulator against one fold and against ``calibrate``."""

import json
import math
import pickle

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.csv as pacsv
import pytest

import navcal
from conftest import REL, assert_same_numbers, run_cli


def cli_json(sim, tmp_path, *flags):
    out = tmp_path / "cli.json"
    run_cli(
        "calibrate", "--camera", sim / "camera.toml", "--obs", sim / "obs.csv",
        "--out", out, "--threads", "1", *flags,
    )
    return json.loads(out.read_text())


def test_path_equals_cli(sim, tmp_path):
    cli = cli_json(sim, tmp_path)
    py = navcal.calibrate(str(sim / "obs.csv"), sim / "camera.toml", threads=1)
    doc = json.loads(py.to_json())
    assert_same_numbers(doc, cli, skip=())
    assert py.verdict["status"] == "converged"


def test_options_equal_cli(sim, tmp_path):
    flags = ["--scheme", "joint", "--model", "strict", "--solver", "lm",
             "--centroid-sigma-px", "0.3", "--fix", "k1"]
    cli = cli_json(sim, tmp_path, *flags)
    py = navcal.calibrate(
        sim / "obs.csv", sim / "camera.toml", scheme="joint", model="strict", solver="lm",
        centroid_sigma_px=0.3, fix=["k1"], threads=1,
    )
    assert_same_numbers(json.loads(py.to_json()), cli, skip=())


def test_attitude_and_robust_equal_cli(sim, tmp_path):
    cli = cli_json(sim, tmp_path, "--attitude-sigma-arcsec", "3", "--robust", "cauchy")
    df = pd.read_csv(sim / "obs.csv")
    py = navcal.calibrate(
        df, sim / "camera.toml", attitude_sigma_arcsec=3.0, robust="cauchy", threads=1
    )
    assert_same_numbers(json.loads(py.to_json()), cli)


@pytest.mark.parametrize("kind", ["dataframe", "pyarrow_table", "pyarrow_batch", "dict", "arrow_file"])
def test_every_obs_kind_equals_cli(sim, tmp_path, kind):
    cli = cli_json(sim, tmp_path)
    csv = sim / "obs.csv"
    if kind == "dataframe":
        obs = pd.read_csv(csv)
    elif kind == "pyarrow_table":
        obs = pacsv.read_csv(csv)
    elif kind == "pyarrow_batch":
        obs = pacsv.read_csv(csv).combine_chunks().to_batches()[0]
    elif kind == "dict":
        df = pd.read_csv(csv)
        obs = {c: df[c].to_numpy() for c in df.columns}
    else:
        obs = tmp_path / "obs.arrow"
        run_cli("convert", csv, obs)
    py = navcal.calibrate(obs, sim / "camera.toml", threads=1)
    doc = json.loads(py.to_json())
    assert_same_numbers(doc, cli)
    if kind != "arrow_file":
        assert doc["input"]["obs_file"].startswith("<")


def test_camera_as_dict(sim, tmp_path):
    tomllib = pytest.importorskip("tomllib", reason="tomllib is Python >= 3.11")
    cli = cli_json(sim, tmp_path)
    camera = tomllib.loads((sim / "camera.toml").read_text())
    py = navcal.calibrate(sim / "obs.csv", camera, threads=1)
    assert_same_numbers(json.loads(py.to_json()), cli)


def test_bad_row_message_is_the_clis(sim, tmp_path):
    lines = (sim / "obs.csv").read_text().splitlines()
    header = lines[0].split(",")
    col = header.index("s")
    fields = lines[4].split(",")
    fields[col] = "abc"
    lines[4] = ",".join(fields)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    r = run_cli("calibrate", "--camera", sim / "camera.toml", "--obs", bad,
                "--out", tmp_path / "x.json", check=False)
    assert r.returncode != 0
    with pytest.raises(navcal.InputError) as e:
        navcal.calibrate(str(bad), sim / "camera.toml")
    msg = str(e.value)
    assert f"{bad}:5:{col + 1} (column `s`): not a number" in msg
    assert msg in r.stderr


def test_bad_row_in_a_dataframe_names_row_and_column(sim):
    df = pd.read_csv(sim / "obs.csv")
    df.loc[3, "s"] = 9999.0
    with pytest.raises(navcal.InputError) as e:
        navcal.calibrate(df, sim / "camera.toml")
    col = list(df.columns).index("s") + 1
    assert str(e.value).startswith(f"<DataFrame>:5:{col} (column `s`): centroid (s, l) = (9999, ")
    df.loc[3, "s"] = float("nan")
    with pytest.raises(navcal.InputError, match=r"<DataFrame>:5:\d+ \(column `s`\): not a finite"):
        navcal.calibrate(df, sim / "camera.toml")
    # Skipped and counted instead, as --skip-bad-rows.
    c = navcal.calibrate(df, sim / "camera.toml", skip_bad_rows=True)
    assert c.input["skipped_rows"] == 1
    assert c.input["rows"] == len(df) - 1


def test_config_errors_are_the_clis(sim, tmp_path):
    r = run_cli("calibrate", "--camera", sim / "camera.toml", "--obs", sim / "obs.csv",
                "--out", tmp_path / "x.json", "--degree", "9", check=False)
    with pytest.raises(navcal.ConfigError) as e:
        navcal.calibrate(sim / "obs.csv", sim / "camera.toml", degree=9)
    assert str(e.value) == "--degree 9: must be a whole number from 1 to 5"
    assert str(e.value) in r.stderr
    with pytest.raises(navcal.ConfigError, match="--fix and --free both name `x0`"):
        navcal.calibrate(sim / "obs.csv", sim / "camera.toml", fix=["x0"], free=["x0"])
    assert issubclass(navcal.InputError, navcal.NavcalError)


def test_json_round_trip_and_errors(sim, tmp_path):
    c = navcal.calibrate(sim / "obs.csv", sim / "camera.toml")
    text = c.to_json()
    back = navcal.Calibration.from_json(text)
    assert back.to_json() == text
    assert back.external == c.external
    assert back.covariance is None
    with pytest.raises(navcal.InputError, match=r"^<json>:1:\d+: "):
        navcal.Calibration.from_json("{\"format\": 3}")


def test_los_equals_cli_and_covariance(sim, tmp_path):
    c = navcal.calibrate(sim / "obs.csv", sim / "camera.toml")
    calib = tmp_path / "calib.json"
    c.write(calib)
    rng = np.random.default_rng(7)
    s = rng.uniform(0, 511, 50)
    l = rng.uniform(0, 511, 50)
    pix = tmp_path / "pix.csv"
    pix.write_text("s,l\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(s, l)))
    out = run_cli("los", "--calib", calib, "--pixels", pix).stdout.splitlines()
    cli = np.array([[float(v) for v in line.split(",")[2:]] for line in out[1:]])
    py = c.los(s, l)
    assert py.shape == (50, 3)
    np.testing.assert_allclose(py, cli, rtol=REL, atol=0)
    np.testing.assert_allclose(np.linalg.norm(py, axis=1), 1.0, rtol=1e-14)
    # Without a dependence the conditions change nothing (as `los --t --temp-c`).
    np.testing.assert_array_equal(c.los(s, l, t=100.0, temp_c=np.full(50, 3.0)), py)
    q = np.tile([1.0, 0.0, 0.0, 0.0], (50, 1))
    np.testing.assert_allclose(c.los(s, l, frame="inertial", q=q), py, rtol=1e-14)
    cov = c.covariance
    names = c.covariance_parameters
    assert cov.shape == (len(names), len(names))
    np.testing.assert_allclose(cov, cov.T, rtol=1e-14, atol=0)
    sd = {f["name"]: f["std_dev"] for f in c.formal["parameters"]}
    assert math.isclose(math.sqrt(cov[0, 0]), sd[names[0]], rel_tol=1e-12)


def batches(sim, pieces):
    df = pd.read_csv(sim / "obs.csv")
    edges = np.linspace(0, len(df), pieces + 1).astype(int)
    return [pa.RecordBatch.from_pandas(df.iloc[a:b], preserve_index=False)
            for a, b in zip(edges[:-1], edges[1:])]


def test_accumulator_pieces_merge_equals_one_fold(sim):
    for stage in ("external", "internal"):
        one = navcal.Accumulator(sim / "camera.toml", stage=stage)
        one.fold(pd.read_csv(sim / "obs.csv"))
        parts = []
        for b in batches(sim, 3):
            a = navcal.Accumulator(sim / "camera.toml", stage=stage)
            parts.append(a.fold(b))
        merged = parts[0].merge(parts[1]).merge(parts[2])
        assert merged.rows == one.rows == 2 * 5150
        np.testing.assert_allclose(merged.normal_matrix(), one.normal_matrix(), rtol=REL, atol=0)
        np.testing.assert_allclose(merged.rhs(), one.rhs(), rtol=REL, atol=0)
        # The step solves N Δ = -b: sums equal to REL give steps equal to REL times the
        # scaled condition number of N (~3e5 for the external stage at the start).
        n = one.normal_matrix()
        d = 1.0 / np.sqrt(np.diag(n))
        kappa = np.linalg.cond(n * np.outer(d, d))
        s1, s2 = merged.solve(), one.solve()
        bound = REL * kappa * np.max(np.abs(s2["step"]))
        assert np.max(np.abs(s1["step"] - s2["step"])) <= bound, (kappa, s1["step"], s2["step"])
        # The step moves the stage's free parameters only.
        free = [one.parameters.index(p) for p in one.free_parameters]
        np.testing.assert_array_equal(np.delete(s1["x"], free), np.delete(one.x, free))
        np.testing.assert_array_equal(s1["x"][free], one.x[free] + s1["step"])


def test_accumulator_pickles_and_bytes(sim):
    a = navcal.Accumulator(sim / "camera.toml", stage="internal")
    a.fold(batches(sim, 2)[0])
    b = pickle.loads(pickle.dumps(a))
    assert b.to_bytes() == a.to_bytes()
    np.testing.assert_array_equal(b.normal_matrix(), a.normal_matrix())
    np.testing.assert_array_equal(b.solve()["x"], a.solve()["x"])
    with pytest.raises(navcal.InputError):
        navcal.Accumulator.from_bytes(b"not an accumulator")


def test_accumulator_passes_converge_to_calibrate(sim):
    """Stepwise by hand: external passes to convergence, then internal passes, each pass a
    map (3 batches) and a reduce; the result is calibrate's to 1e-6 of each formal σ."""
    c = navcal.calibrate(sim / "obs.csv", sim / "camera.toml", threads=1)
    pieces = batches(sim, 3)
    x = None
    for stage in ("external", "internal"):
        acc = navcal.Accumulator(sim / "camera.toml", stage=stage, x=x)
        for _ in range(30):
            parts = [acc.at(acc.x).fold(b) for b in pieces]
            total = parts[0].merge(parts[1]).merge(parts[2])
            sol = total.solve()
            acc = acc.at(sol["x"])
            if sol["scaled_step"] < 1e-10:
                break
        else:
            pytest.fail(f"stage {stage} did not converge")
        x = acc.x
    target = navcal.Accumulator(sim / "camera.toml", calibration=c, stage="internal").x
    cov_sd = {}
    for _stage, (names, cov) in c.covariances.items():
        cov_sd.update({n: math.sqrt(cov[i, i]) for i, n in enumerate(names)})
    for name, got, want in zip(acc.parameters, x, target):
        assert abs(got - want) <= 1e-6 * cov_sd[name], f"{name}: {got} vs {want}"


def test_iteration_cap_raises_not_converged_with_the_result(sim):
    with pytest.raises(navcal.NotConverged) as e:
        navcal.calibrate(sim / "obs.csv", sim / "camera.toml", max_iterations=1)
    err = e.value
    assert err.verdict["status"] == "not_converged"
    assert err.verdict["stage"] == "external"
    stages = err.calibration.summary
    assert stages[0]["summary"]["iterations"] == 1
    # allow_unconverged returns the same calibration instead of raising.
    cal = navcal.calibrate(sim / "obs.csv", sim / "camera.toml", max_iterations=1,
                           allow_unconverged=True)
    assert cal.to_json() == err.calibration.to_json()
    with pytest.raises(navcal.ConfigError, match="at least 1"):
        navcal.calibrate(sim / "obs.csv", sim / "camera.toml", max_iterations=0)


def _stub_keywords(tree, name, cls=None):
    """The keyword-only parameters of function ``name`` (or ``cls.__init__``) in a stub."""
    import ast

    for node in tree.body:
        if cls is not None and isinstance(node, ast.ClassDef) and node.name == cls:
            return _stub_keywords(node, "__init__")
        if cls is None and isinstance(node, ast.FunctionDef) and node.name == name:
            return [a.arg for a in node.args.kwonlyargs]
    raise AssertionError(f"no {cls or name} in the stub")


def test_one_option_schema_for_every_front_end():
    """Issue 23, move 1: the calibration options are declared once (the request's clap +
    serde struct); the CLI's flags, the Python signatures, the Spark signature and the ``.pyi``
    stubs all list exactly them, and an unknown keyword names the valid ones."""
    import ast
    import inspect
    import pathlib
    import navcal.spark

    names = [o["name"] for o in navcal.OPTIONS]
    assert "max_iterations" in names and "centroid_sigma_from_file" in names
    help_text = run_cli("calibrate", "--help").stdout
    for o in navcal.OPTIONS:
        assert o["flag"] in help_text, o["flag"]
    kw = lambda f: [p.name for p in inspect.signature(f).parameters.values()
                    if p.kind == p.KEYWORD_ONLY]
    assert set(names) <= set(kw(navcal.calibrate))
    assert set(names) - {"solver", "threads"} <= set(kw(navcal.Accumulator))
    assert "solver" not in kw(navcal.Accumulator)
    assert set(names) - {"threads"} <= set(kw(navcal.spark.calibrate))
    stub = ast.parse(pathlib.Path(navcal.__file__).with_suffix(".pyi").read_text())
    own = {"from_", "skip_bad_rows", "spill", "allow_unconverged"}
    assert set(_stub_keywords(stub, "calibrate")) == set(names) | own
    assert set(_stub_keywords(stub, None, cls="Accumulator")) == set(names) - {"solver", "threads"}
    for o in navcal.OPTIONS:
        assert o["name"] in navcal.calibrate.__doc__
    with pytest.raises(TypeError, match="max_iterations"):
        navcal.calibrate("obs.csv", "camera.toml", max_iteration=3)

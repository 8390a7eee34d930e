"""The images front end from Python (navcal.extract, navcal.identify) against the CLI's
``extract`` and ``identify`` on images rendered by ``navcal render``: the same stars and
observations (numbers to 1e-12 relative, ids exact), numpy-array input equal to file input,
lost in space, the CLI's errors, and extract → identify → calibrate (per-row σ) equal to
the CLI's calibration JSON."""

import csv
import json
import math

import numpy as np
import pandas as pd
import pytest

import navcal
from conftest import run_cli
from test_navcal import assert_same_numbers

REL = 1e-12
# A wider field (5.1°) so that lost in space has stars to match: a 512 × 512 detector of
# 21 µm pixels behind a 120 mm lens (the ground camera states 122 mm), a synthetic catalog of
# 60 000 stars to magnitude 8.5 (about 33 stars an image; small, as the tests run a debug
# build).
WIDE = """seed = 5
images = 3
[camera.detector]
width = 512
height = 512
pixel_pitch_mm = 0.021
[camera.truth]
focal_mm = 120.0
x0_px = 0.0
y0_px = 0.0
phi_deg = 0.0
omega_deg = 0.0
kappa_deg = 0.0
k1 = 0.0
p1 = 0.0
p2 = 0.0
[ground.internal]
model = "pinhole"
focal_mm = 122.0
x0_px = 0.0
y0_px = 0.0
[catalog]
count = 60000
mag_limit = 8.5
[render]
aperture_mm = 20
"""
WIDE_CATALOG = "synthetic:2016:60000:8.5"


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def assert_columns_equal(table, rows, columns, strings=("file", "flags", "correction",
                                                         "status", "reason", "lis_status"),
                         rel=REL, abs_tol=0.0):
    """Every column of the CLI file's ``rows`` equals ``table``'s: strings and integers
    exactly, floats to ``rel`` relative (or ``abs_tol``); an empty field is NaN."""
    n = len(rows)
    for c in columns:
        got = table[c]
        assert len(got) == n, c
        for i, r in enumerate(rows):
            want = r[c]
            if c in strings:
                assert got[i] == want, f"{c}[{i}]: {got[i]!r} != {want!r}"
            elif want == "":
                assert math.isnan(got[i]), f"{c}[{i}]: {got[i]!r} != empty"
            elif np.issubdtype(np.asarray(got).dtype, np.integer):
                assert int(got[i]) == int(want), f"{c}[{i}]: {got[i]} != {want}"
            else:
                assert math.isclose(float(got[i]), float(want), rel_tol=rel, abs_tol=abs_tol), (
                    f"{c}[{i}]: {got[i]!r} != {want}"
                )


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """render-small (4 images of the paper's camera, hot pixels and cosmic rays) in FITS,
    TIFF and PNG."""
    d = tmp_path_factory.mktemp("render")
    config = navcal_root() / "adapters/images/configs/render-small.toml"
    for fmt in ("fits", "tiff", "png"):
        run_cli("render", config, "--out", d / fmt, "--format", fmt)
    return d


@pytest.fixture(scope="module")
def wide(tmp_path_factory):
    d = tmp_path_factory.mktemp("wide")
    (d / "wide.toml").write_text(WIDE)
    run_cli("render", d / "wide.toml", "--out", d / "r")
    return d


def navcal_root():
    from conftest import ROOT

    return ROOT


def cli_extract(d, out, *flags):
    run_cli("extract", "--camera", d / "camera.toml", "--out", out, d, *flags)
    return read_csv(out)


@pytest.mark.parametrize("fmt", ["fits", "tiff", "png"])
def test_extract_equals_cli(rendered, tmp_path, fmt):
    d = rendered / fmt
    rows = cli_extract(d, tmp_path / "stars.csv")
    stars = navcal.extract(str(d), d / "camera.toml")
    assert len(rows) >= 25
    assert_columns_equal(stars, rows, navcal.images.STARS_COLUMNS)
    # The same stars as a DataFrame.
    df = navcal.extract(str(d), d / "camera.toml", as_pandas=True)
    assert list(df.columns) == list(navcal.images.STARS_COLUMNS)
    assert np.array_equal(df["s"].to_numpy(), stars["s"])


def test_extract_options_equal_cli(rendered, tmp_path):
    d = rendered / "fits"
    flags = ["--centroider", "weighted", "--psf-sigma-px", "1.2", "--threshold-sigma", "4",
             "--min-area", "3", "--saturation", "60000", "--gain", "2", "--background-tile", "32",
             "--read-noise", "40"]
    rows = cli_extract(d, tmp_path / "stars.csv", *flags)
    stars = navcal.extract(
        d, d / "camera.toml", centroider="weighted", psf_sigma_px=1.2, threshold_sigma=4,
        min_area=3, saturation=60000, gain=2, background_tile=32, read_noise=40,
    )
    assert_columns_equal(stars, rows, navcal.images.STARS_COLUMNS)
    # The read noise reaches the core: a floor far above the sky's noise loses the faint
    # stars and widens the others' σ.
    plain = navcal.extract(d, d / "camera.toml")
    noisy = navcal.extract(d, d / "camera.toml", read_noise=2000)
    assert len(noisy["s"]) < len(plain["s"]) or (
        np.median(noisy["sigma_s"]) > 1.5 * np.median(plain["sigma_s"])
    )


def test_one_extraction_schema_for_the_cli_and_python():
    """Issue 23: the extraction options are declared once (``ExtractRequest``: clap + serde);
    ``navcal extract --help``, ``navcal.extract``'s signature, docstring and ``.pyi`` stub all
    list exactly them, and an unknown keyword names the valid ones."""
    import ast
    import inspect
    import pathlib

    from test_navcal import _stub_keywords

    names = [o["name"] for o in navcal.images.EXTRACT_OPTIONS]
    assert "read_noise" in names and "background_tile" in names
    help_text = run_cli("extract", "--help").stdout
    for o in navcal.images.EXTRACT_OPTIONS:
        assert o["flag"] in help_text, o["flag"]
        assert o["name"] in navcal.extract.__doc__
    kw = [p.name for p in inspect.signature(navcal.extract).parameters.values()
          if p.kind == p.KEYWORD_ONLY]
    own = {"skip_bad_images", "as_pandas"}
    assert set(kw) == set(names) | own
    stub = ast.parse(pathlib.Path(navcal.images.__file__).with_suffix(".pyi").read_text())
    assert set(_stub_keywords(stub, "extract")) == set(names) | own
    with pytest.raises(TypeError, match="background_tile"):
        navcal.extract(np.zeros((64, 64), np.uint16), treshold_sigma=4)
    with pytest.raises(navcal.ConfigError, match="read_noise"):
        navcal.extract(np.zeros((64, 64), np.uint16), read_noise=-1)


def test_one_identification_schema_for_the_cli_and_python():
    """Issue 23: the identification options are declared once (``IdentifyRequest``: clap +
    serde); ``navcal identify --help``, ``navcal.identify``'s signature, docstring and ``.pyi``
    stub list exactly them; an unknown keyword names the valid ones, and a value out of
    range is refused with the CLI's words before any file is read."""
    import ast
    import inspect
    import pathlib

    from test_navcal import _stub_keywords

    names = [o["name"] for o in navcal.images.IDENTIFY_OPTIONS]
    assert names[:2] == ["prior", "mag_limit"] and "min_snr" in names
    help_text = run_cli("identify", "--help").stdout
    for o in navcal.images.IDENTIFY_OPTIONS:
        assert o["flag"] in help_text, o["flag"]
        assert o["name"] in navcal.identify.__doc__
    kw = [p.name for p in inspect.signature(navcal.identify).parameters.values()
          if p.kind == p.KEYWORD_ONLY]
    own = {"catalog_format", "lis_db", "fov_deg", "lis_mag_limit", "false_match_threshold",
           "as_pandas"}
    assert set(kw) == set(names) | own
    stub = ast.parse(pathlib.Path(navcal.images.__file__).with_suffix(".pyi").read_text())
    assert set(_stub_keywords(stub, "identify")) == set(names) | own
    stars = {"image": [0], "s": [1.0], "l": [1.0], "sigma_s": [0.1], "sigma_l": [0.1],
             "flux": [1.0], "snr": [10.0]}
    with pytest.raises(TypeError, match="tolerance_px"):
        navcal.identify(stars, "no-camera.toml", "synthetic", tolerance=4)
    with pytest.raises(navcal.ConfigError, match=r"\[1800, 2300\]"):
        navcal.identify(stars, "no-camera.toml", "synthetic", epoch=-5000)


def fits_pixels(path):
    """The pixels of a FITS file of ``navcal render`` (BITPIX 16, BZERO 32768) as uint16,
    read here by hand so the test does not use navcal's reader."""
    data = path.read_bytes()
    cards = {}
    at = 0
    while True:
        card = data[at:at + 80].decode("ascii")
        at += 80
        key = card[:8].strip()
        if key == "END":
            break
        if card[8:10] == "= ":
            cards[key] = card[10:].split("/")[0].strip()
    start = ((at + 2879) // 2880) * 2880
    w, h = int(cards["NAXIS1"]), int(cards["NAXIS2"])
    assert int(cards["BITPIX"]) == 16 and float(cards["BZERO"]) == 32768.0
    raw = np.frombuffer(data, dtype=">i2", count=w * h, offset=start).reshape(h, w)
    return (raw.astype(np.int32) + 32768).astype(np.uint16)


def numeric(stars):
    return {c: v for c, v in stars.items() if c != "file"}


def test_array_input_equals_path_input(rendered):
    d = rendered / "fits"
    files = sorted(d.glob("image_*.fits"))
    by_path = navcal.extract([str(f) for f in files], d / "camera.toml")
    arrays = [fits_pixels(f) for f in files]
    for dtype in (np.uint16, np.float32, np.float64):
        by_array = navcal.extract([a.astype(dtype) for a in arrays], d / "camera.toml")
        for c, v in numeric(by_path).items():
            assert np.array_equal(by_array[c], v), (dtype, c)
        assert list(by_array["file"][:1]) == ["<array 0>"]
    # Without a camera an array is taken as stored (the render's readout is the identity).
    one = navcal.extract(arrays[1])
    first = by_path["image"] == 1
    assert np.array_equal(one["s"], by_path["s"][first])
    # uint8: the same values as float64.
    small = (arrays[0] // 256).astype(np.uint8)
    a8 = navcal.extract(small, psf_sigma_px=1.0, threshold_sigma=3)
    a64 = navcal.extract(small.astype(np.float64), psf_sigma_px=1.0, threshold_sigma=3)
    for c, v in numeric(a64).items():
        assert np.array_equal(a8[c], v), c


def test_bad_images_raise_clearly(rendered, tmp_path):
    d = rendered / "fits"
    cam = d / "camera.toml"
    missing = tmp_path / "nope.fits"
    with pytest.raises(navcal.InputError, match=str(missing)):
        navcal.extract(missing, cam)
    with pytest.raises(navcal.InputError, match=r"<array 0>: a 2-dimensional array of dtype int32: an image is a path or a 2-D numpy array of uint8"):
        navcal.extract(np.zeros((512, 512), dtype=np.int32), cam)
    with pytest.raises(navcal.InputError, match=r"a 3-dimensional array"):
        navcal.extract(np.zeros((2, 512, 512), dtype=np.float32), cam)
    with pytest.raises(navcal.InputError, match=r"image `<array 0>`: wrong size: 100 x 50 pixels"):
        navcal.extract(np.zeros((50, 100), dtype=np.uint16), cam)
    text = tmp_path / "notes.fits"
    text.write_text("not an image\n")
    r = run_cli("extract", "--camera", cam, "--out", tmp_path / "s.csv", text, check=False)
    assert r.returncode == 1
    with pytest.raises(navcal.InputError) as e:
        navcal.extract(text, cam)
    assert f"image `{text}`: not an image file" in str(e.value)
    assert str(e.value) in r.stderr
    # skipped as the CLI skips it, the batch goes on.
    good = d / "image_00000.fits"
    with pytest.warns(UserWarning, match=r"navcal: skipped image 0: image `.*notes.fits`: not an image"):
        stars = navcal.extract([text, good], cam, skip_bad_images=True)
    assert set(stars["image"].tolist()) == {1}
    with pytest.raises(navcal.ConfigError, match="psf_sigma_px"):
        navcal.extract(good, cam, psf_sigma_px=0.1)
    with pytest.raises(navcal.ConfigError, match="centroider"):
        navcal.extract(good, cam, centroider="moments")


OBS_COLUMNS = ["image", "q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg", "star_id", "mag",
               "sigma_s", "sigma_l"]
REPORT_COLUMNS = ["image", "file", "detections", "matched", "unmatched_detections",
                  "unmatched_predictions", "correction_x_arcsec", "correction_y_arcsec",
                  "correction_z_arcsec", "correction_arcsec", "residual_rms_px", "correction",
                  "status", "reason"]


def cli_identify(d, stars, out, *flags):
    run_cli("identify", "--camera", d / "camera.toml", "--stars", stars, "--out", out, *flags)
    return read_csv(out), read_csv(out.with_name(out.stem + ".identify.csv"))


def test_identify_equals_cli(rendered, tmp_path):
    d = rendered / "fits"
    rows = cli_extract(d, tmp_path / "stars.csv")
    obs_rows, report = cli_identify(d, tmp_path / "stars.csv", tmp_path / "obs.csv",
                                    "--attitude", d / "attitude.csv", "--catalog", "synthetic")
    stars = navcal.extract(d, d / "camera.toml")
    assert len(stars["s"]) == len(rows)
    found = navcal.identify(stars, d / "camera.toml", "synthetic", attitude=d / "attitude.csv")
    assert len(obs_rows) >= 25
    assert_columns_equal(found.observations, obs_rows, OBS_COLUMNS)
    # The report's numbers are printed to 3 (arcsec) and 4 (px) decimals.
    assert_columns_equal(found.images, report, REPORT_COLUMNS, rel=0.0, abs_tol=5.1e-4)
    assert found.common["images_agreeing"] == 4
    assert found.mode == "auto" and found.zero_point is not None
    # The stars file itself, and the attitudes as a DataFrame or {image: q}, give the same.
    att = pd.read_csv(d / "attitude.csv")
    again = navcal.identify(tmp_path / "stars.csv", d / "camera.toml", "synthetic", attitude=att)
    assert_columns_equal(again.observations, obs_rows, OBS_COLUMNS)
    q = {int(r.image): (r.q0, r.q1, r.q2, r.q3) for r in att.itertuples()}
    df = navcal.identify(pd.read_csv(tmp_path / "stars.csv"), d / "camera.toml", "synthetic",
                         attitude=q, as_pandas=True)
    assert list(df.observations.columns) == OBS_COLUMNS
    assert np.array_equal(df.observations["ra_deg"].to_numpy(), found.observations["ra_deg"])


def test_identify_options_equal_cli(rendered, tmp_path):
    d = rendered / "fits"
    cli_extract(d, tmp_path / "stars.csv")
    obs_rows, report = cli_identify(
        d, tmp_path / "stars.csv", tmp_path / "obs.csv", "--attitude", d / "attitude.csv",
        "--catalog", "synthetic", "--prior", "per-image", "--tolerance-px", "2.5",
        "--min-stars", "5", "--min-snr", "8",
    )
    found = navcal.identify(tmp_path / "stars.csv", d / "camera.toml", "synthetic",
                            attitude=d / "attitude.csv", prior="per-image", tolerance_px=2.5,
                            min_stars=5, min_snr=8)
    assert_columns_equal(found.observations, obs_rows, OBS_COLUMNS)
    assert_columns_equal(found.images, report, REPORT_COLUMNS, rel=0.0, abs_tol=5.1e-4)


def test_lost_in_space_equals_cli(wide, tmp_path):
    d = wide / "r"
    cli_extract(d, tmp_path / "stars.csv")
    obs_rows, report = cli_identify(d, tmp_path / "stars.csv", tmp_path / "obs.csv",
                                    "--catalog", WIDE_CATALOG, "--fov-deg", "4..6")
    found = navcal.identify(navcal.extract(d, d / "camera.toml"), d / "camera.toml",
                            WIDE_CATALOG, fov_deg=(4, 6))
    assert len(obs_rows) > 90
    assert_columns_equal(found.observations, obs_rows, OBS_COLUMNS)
    assert_columns_equal(found.images, report, REPORT_COLUMNS + ["lis_status", "lis_matched"],
                         rel=0.0, abs_tol=5.1e-4)
    assert_columns_equal(found.images, report, ["q0", "q1", "q2", "q3"], rel=0.0, abs_tol=5.1e-13)
    assert_columns_equal(found.images, report, ["fov_deg"], rel=0.0, abs_tol=5.1e-5)
    assert_columns_equal(found.images, report, ["false_match_probability"], rel=5.1e-4)
    assert list(found.images["lis_status"]) == ["solved"] * 3
    assert found.fov_deg == pytest.approx(5.13, abs=0.01)
    # A database file gives the same.
    db = tmp_path / "db.lis"
    run_cli("lis-db", "build", "--catalog", WIDE_CATALOG, "--fov-deg", "4..6",
            "--mag-limit", "7", "--out", db)
    from_file = navcal.identify(tmp_path / "stars.csv", d / "camera.toml", WIDE_CATALOG,
                                lis_db=db, fov_deg=(4, 6))
    assert_columns_equal(from_file.observations, obs_rows, OBS_COLUMNS)


def test_identify_errors_are_the_clis(rendered, tmp_path):
    d = rendered / "fits"
    cam = d / "camera.toml"
    stars = navcal.extract(d, cam)
    with pytest.raises(navcal.ConfigError, match="lis_db=PATH .* or fov_deg="):
        navcal.identify(stars, cam, "synthetic")
    with pytest.raises(navcal.InputError, match="catalog nosuch.dat: "):
        navcal.identify(stars, cam, "nosuch.dat", attitude=d / "attitude.csv")
    with pytest.raises(navcal.ConfigError, match="prior"):
        navcal.identify(stars, cam, "synthetic", attitude=d / "attitude.csv", prior="both")
    partial = {k: v for k, v in stars.items() if k != "snr"}
    with pytest.raises(navcal.InputError, match=r"<stars dict>: missing column\(s\) `snr`"):
        navcal.identify(partial, cam, "synthetic", attitude=d / "attitude.csv")
    bad = dict(stars, s=stars["s"].copy())
    bad["s"][2] = np.nan
    with pytest.raises(navcal.InputError, match=r"<stars dict>:4:3 \(column `s`\)"):
        navcal.identify(bad, cam, "synthetic", attitude=d / "attitude.csv")
    # An image without an attitude: the CLI's message at the stars' line.
    att = pd.read_csv(d / "attitude.csv")
    att = att[att.image != 2]
    cli_extract(d, tmp_path / "stars.csv")
    att.to_csv(tmp_path / "att.csv", index=False)
    r = run_cli("identify", "--camera", cam, "--stars", tmp_path / "stars.csv", "--attitude",
                tmp_path / "att.csv", "--catalog", "synthetic", "--out", tmp_path / "o.csv",
                check=False)
    with pytest.raises(navcal.InputError) as e:
        navcal.identify(tmp_path / "stars.csv", cam, "synthetic", attitude=tmp_path / "att.csv")
    # The files name their images, so they are paired by name (issue 21): the message says
    # which image has no row and in which file.
    assert "image 2 `" in str(e.value) and "has no row in" in str(e.value)
    assert "att.csv" in str(e.value)
    assert str(e.value) in r.stderr


def test_extract_identify_calibrate_equals_cli(wide, tmp_path):
    """Images → stars → observations → calibration, all from Python, weighted by each
    star's own centroid σ, against the CLI's three commands on the same images."""
    d = wide / "r"
    cli_extract(d, tmp_path / "stars.csv")
    cli_identify(d, tmp_path / "stars.csv", tmp_path / "obs.csv",
                 "--catalog", WIDE_CATALOG, "--fov-deg", "4..6")
    out = tmp_path / "calib.json"
    flags = ["--model", "polynomial", "--degree", "2", "--centroid-sigma-from-file",
             "--threads", "1"]
    run_cli("calibrate", "--camera", d / "camera.toml", "--obs", tmp_path / "obs.csv",
            "--out", out, *flags)
    cli = json.loads(out.read_text())

    stars = navcal.extract(d, d / "camera.toml")
    found = navcal.identify(stars, d / "camera.toml", WIDE_CATALOG, fov_deg=(4, 6))
    cal = navcal.calibrate(found.observations, d / "camera.toml", model="polynomial", degree=2,
                           centroid_sigma_from_file=True, threads=1)
    assert_same_numbers(json.loads(cal.to_json()), cli)
    assert cal.verdict["status"] == "converged"
    # The per-row σ changed the answer: without it the rows weigh alike.
    flat = navcal.calibrate(found.observations, d / "camera.toml", model="polynomial",
                            degree=2, threads=1)
    assert flat.summary[-1]["summary"]["final_cost"] != cal.summary[-1]["summary"]["final_cost"]
    # The same flag on the CLI's file.
    by_path = navcal.calibrate(tmp_path / "obs.csv", d / "camera.toml", model="polynomial",
                               degree=2, centroid_sigma_from_file=True, threads=1)
    assert_same_numbers(json.loads(by_path.to_json()), cli, skip=())


def test_centroid_sigma_from_file_needs_the_columns(sim):
    obs = pd.read_csv(sim / "obs.csv")
    obs = obs.drop(columns=[c for c in ("sigma_s", "sigma_l") if c in obs.columns])
    with pytest.raises(navcal.NavcalError, match="sigma"):
        navcal.calibrate(obs, sim / "camera.toml", centroid_sigma_from_file=True)

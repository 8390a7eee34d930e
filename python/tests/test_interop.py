"""The exchange formats checked by each ecosystem's own library (docs/interop.md): SPICE kernels
by spiceypy (``pxform`` equals navcal's mounting matrix to 1e-12, ``getfov``'s boresight and
corners are navcal's lines of sight), FITS WCS TAN-SIP by astropy (``all_pix2world`` agrees with
``navcal los --frame inertial`` to 0.05 px over the whole detector, ``all_world2pix`` inverts it),
OpenCV's model by opencv-python-headless (``cv2.FileStorage`` reads it, ``cv2.undistortPoints``
of navcal's pixels gives navcal's tangents to 0.05 px), on the paper's camera and on the
wide-field camera of docs/experiments/wide-field.toml. The CLI is the one the conftest names."""

import io
import json
import math
import warnings

import numpy as np
import pytest

from conftest import ROOT, run_cli

cv2 = pytest.importorskip("cv2")
spiceypy = pytest.importorskip("spiceypy")
wcs_mod = pytest.importorskip("astropy.wcs")
fits = pytest.importorskip("astropy.io.fits")

# The tolerances.
LOS_PX = 0.05
PXFORM_TOL = 1e-12
ATTITUDE = (0.7, 0.2, -0.3, 0.5)


def unit(q):
    q = np.asarray(q, float)
    return q / np.linalg.norm(q)


@pytest.fixture(scope="session")
def calibs(sim, tmp_path_factory):
    """{name: calib.json}: the paper's camera calibrated as a cubic and as the strict model
    from the conftest's simulation, and the wide-field camera calibrated as the strict model
    from its own (docs/experiments/wide-field.toml)."""
    d = tmp_path_factory.mktemp("calibs")
    out = {}
    for name, model in [("paper-polynomial", "polynomial"), ("paper-strict", "strict")]:
        out[name] = d / f"{name}.json"
        run_cli("calibrate", "--camera", sim / "camera.toml", "--obs", sim / "obs.csv",
                "--out", out[name], "--model", model)
    wide = d / "wide"
    run_cli("simulate", ROOT / "docs/experiments/wide-field.toml", "--out", wide)
    out["wide-strict"] = d / "wide-strict.json"
    run_cli("calibrate", "--camera", wide / "camera.toml", "--obs", wide / "obs.csv",
            "--out", out["wide-strict"], "--model", "strict")
    return out


def detector(calib):
    d = json.loads(calib.read_text())["internal"]["detector"]
    return d["width"], d["height"]


def mounting_matrix(calib):
    """M = Ry(pitch) Rx(roll) Rz(yaw)ᵀ of docs/spec.md §2, written out here from the spec."""
    e = json.loads(calib.read_text())["external"]
    p, r, y = (math.radians(e[k]) for k in ("pitch_deg", "roll_deg", "yaw_deg"))
    ry = np.array([[math.cos(p), 0, -math.sin(p)], [0, 1, 0], [math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return ry @ rx @ rz.T


def los(calib, tmp_path, s, l, q=None):
    """`navcal los` of pixels (s, l): ADCS frame, or inertial for attitude q."""
    px = tmp_path / "px.csv"
    if q is None:
        rows = "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(s, l))
        px.write_text("s,l\n" + rows + "\n")
        r = run_cli("los", "--calib", calib, "--pixels", px)
    else:
        qs = ",".join(repr(float(v)) for v in q)
        rows = "\n".join(f"{float(a)!r},{float(b)!r},{qs}" for a, b in zip(s, l))
        px.write_text("s,l,q0,q1,q2,q3\n" + rows + "\n")
        r = run_cli("los", "--calib", calib, "--pixels", px, "--frame", "inertial")
    return np.loadtxt(io.StringIO(r.stdout), delimiter=",", skiprows=1)[:, 2:]


def ifov_rad(calib, tmp_path):
    """The angle one pixel subtends at the detector centre, from navcal's own LOS."""
    w, h = detector(calib)
    c = ((w - 1) / 2, (h - 1) / 2)
    v = los(calib, tmp_path, [c[0], c[0] + 1], [c[1], c[1]])
    return math.atan2(np.linalg.norm(np.cross(v[0], v[1])), v[0] @ v[1])


def angles(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


def whole_detector(w, h, n=41):
    """Pixels over the whole physical area, outer edges included (docs/spec.md §2)."""
    s, l = np.meshgrid(np.linspace(-0.5, w - 0.5, n), np.linspace(-0.5, h - 0.5, n))
    return s.ravel(), l.ravel()


@pytest.mark.parametrize("name", ["paper-polynomial", "paper-strict", "wide-strict"])
def test_spice_kernels_load_in_spiceypy(calibs, tmp_path, name):
    calib = calibs[name]
    out = tmp_path / "spice"
    run_cli("export", "--calib", calib, "--to", "spice", "--out", out)
    spiceypy.kclear()
    try:
        spiceypy.furnsh(str(out / "navcal_camera.tf"))
        spiceypy.furnsh(str(out / "navcal_camera.ti"))
        m = np.array(spiceypy.pxform("NAVCAL_SPACECRAFT", "NAVCAL_CAMERA", 0.0))
        assert np.abs(m - mounting_matrix(calib)).max() <= PXFORM_TOL
        shape, frame, bsight, n, bounds = spiceypy.getfov(-999100, 4)
    finally:
        spiceypy.kclear()
    assert (shape, frame, n) == ("POLYGON", "NAVCAL_CAMERA", 4)
    w, h = detector(calib)
    s = [(w - 1) / 2, -0.5, w - 0.5, w - 0.5, -0.5]
    l = [(h - 1) / 2, -0.5, -0.5, h - 0.5, h - 0.5]
    cam = los(calib, tmp_path, s, l) @ m.T  # ADCS → camera frame: M u
    want = np.vstack([cam[0], cam[1:]])
    got = np.vstack([np.asarray(bsight) / np.linalg.norm(bsight),
                     np.asarray(bounds) / np.linalg.norm(bounds, axis=1)[:, None]])
    print(f"spice {name}: pxform {np.abs(m - mounting_matrix(calib)).max():.1e}, getfov {angles(got, want).max():.1e} rad")
    assert angles(got, want).max() <= 1e-12


@pytest.mark.parametrize("name", ["paper-polynomial", "paper-strict", "wide-strict"])
def test_fits_wcs_agrees_with_navcal_in_astropy(calibs, tmp_path, name):
    calib = calibs[name]
    out = tmp_path / "image.wcs"
    q = unit(ATTITUDE)
    r = run_cli("export", "--calib", calib, "--to", "fits-wcs", "--out", out,
                "--attitude", ",".join(repr(float(v)) for v in q))
    report = json.loads(r.stdout)["sip"]
    assert report["max_px"] <= 0.01
    header = fits.getheader(out)
    assert header["CTYPE1"] == "RA---TAN-SIP" and header["A_ORDER"] == report["order"]
    with warnings.catch_warnings():
        # A header without data (NAXIS = 0), as astrometry.net writes them too.
        warnings.simplefilter("ignore", wcs_mod.FITSFixedWarning)
        w = wcs_mod.WCS(header)
    width, height = detector(calib)
    s, l = whole_detector(width, height)
    # FITS pixels are 1-based: navcal's (s, l) is FITS (s + 1, l + 1).
    ra, dec = w.all_pix2world(s + 1, l + 1, 1)
    ra, dec = np.radians(ra), np.radians(dec)
    sky = np.column_stack([np.cos(ra) * np.cos(dec), np.sin(ra) * np.cos(dec), np.sin(dec)])
    nav = los(calib, tmp_path, s, l, q)
    err_px = angles(sky, nav) / ifov_rad(calib, tmp_path)
    print(f"fits-wcs {name}: SIP order {report['order']}, astropy max {err_px.max():.2e} px")
    assert err_px.max() <= LOS_PX, f"{name}: {err_px.max()} px"
    # all_world2pix inverts it.
    p1, p2 = w.all_world2pix(np.degrees(ra), np.degrees(dec), 1, tolerance=1e-8, maxiter=50)
    back = np.hypot(p1 - 1 - s, p2 - 1 - l)
    print(f"fits-wcs {name}: all_world2pix max {back.max():.2e} px")
    assert back.max() <= LOS_PX, f"{name}: world2pix {back.max()} px"
    # The inverse polynomials AP, BP too (astropy's sip_foc2pix).
    assert w.sip is not None and w.sip.ap is not None


@pytest.mark.parametrize("name,ext", [("paper-strict", "yml"), ("wide-strict", "yml"),
                                      ("wide-strict", "json")])
def test_opencv_undistort_gives_navcal_tangents(calibs, tmp_path, name, ext):
    calib = calibs[name]
    out = tmp_path / f"camera.{ext}"
    r = run_cli("export", "--calib", calib, "--to", "opencv", "--out", out)
    report = json.loads(r.stdout)["opencv"]
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    # The detector's rotation on its mount (OpenCV's camera matrix has none): R turns
    # OpenCV's camera frame into navcal's.
    r = fs.getNode("rectification_matrix").mat()
    fs.release()
    assert k.shape == (3, 3) and d.shape == (1, 5) and r.shape == (3, 3)
    width, height = detector(calib)
    s, l = whole_detector(width, height)
    pts = np.column_stack([s, l]).reshape(-1, 1, 2).astype(np.float64)
    und = cv2.undistortPoints(pts, k, d, R=r).reshape(-1, 2)
    # navcal's tangents: u_C = M u_ADCS ∝ (−tx, −ty, 1).
    cam = los(calib, tmp_path, s, l) @ mounting_matrix(calib).T
    t = np.column_stack([-cam[:, 0] / cam[:, 2], -cam[:, 1] / cam[:, 2]])
    err_px = np.hypot(*(und - t).T) / ifov_rad(calib, tmp_path)
    print(f"opencv {name}: undistortPoints max {err_px.max():.2e} px; fit {report}")
    assert err_px.max() <= LOS_PX, f"{name}: {err_px.max()} px (fit said {report})"


def test_opencv_refuses_a_model_it_cannot_hold(tmp_path, calibs):
    # A cubic with a strong x² term in tx: no lens does that, OpenCV has no coefficient for it.
    doc = json.loads(calibs["paper-polynomial"].read_text())
    doc["internal"]["ax"][4] += 2e-6
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    out = tmp_path / "camera.yml"
    r = run_cli("export", "--calib", bad, "--to", "opencv", "--out", out, check=False)
    assert r.returncode == 1
    assert "cannot represent" in r.stderr and "px at worst" in r.stderr, r.stderr
    assert not out.exists()
    r = run_cli("export", "--calib", bad, "--to", "opencv", "--out", out, "--allow-residual")
    assert out.exists() and json.loads(r.stdout)["opencv"]["max_px"] > LOS_PX


def test_python_export_and_import_equal_the_cli(calibs, tmp_path):
    import navcal

    calib = calibs["wide-strict"]
    rep = navcal.export(calib, "spice", tmp_path / "k")
    cli = json.loads(run_cli("export", "--calib", calib, "--to", "spice", "--out", tmp_path / "k2").stdout)
    assert rep["format"] == cli["format"] == "spice" and rep["model"] == "strict"
    for a, b in zip(rep["files"], cli["files"]):
        assert open(a).read().replace(str(tmp_path / "k"), "") == open(b).read().replace(str(tmp_path / "k2"), "")
    back = tmp_path / "back.json"
    imp = navcal.import_solution("spice", rep["files"], back)
    assert imp["model"] == "strict"
    s, l = whole_detector(*detector(calib), n=5)
    assert angles(los(calib, tmp_path, s, l), los(back, tmp_path, s, l)).max() < 1e-14
    with pytest.raises(navcal.ConfigError, match="--attitude"):
        navcal.export(calib, "fits-wcs", tmp_path / "x.wcs")
    with pytest.raises(navcal.InputError, match="missing keyword"):
        navcal.import_solution("spice", [rep["files"][1]], tmp_path / "y.json")
    # The calibrated cubic of the paper's camera has terms no lens model has.
    with pytest.raises(navcal.NotRepresentable, match="px at worst"):
        navcal.export(calibs["paper-polynomial"], "opencv", tmp_path / "c.yml")
    assert not (tmp_path / "c.yml").exists()
    # astrometry.net's match list of a real frame, through Python.
    data = ROOT / "adapters/interop/tests/data/astrometry_net"
    imp = navcal.import_solution("corr", data / "test01.corr", tmp_path / "obs.csv")
    assert imp["rows"] == 120 and imp["images"] == 1

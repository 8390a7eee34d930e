#!/usr/bin/env python3
"""Peer comparison for navcal: the paper's stepwise calibration with numpy/scipy.

Reads the same observation CSV (docs/spec.md §8) and camera TOML (docs/spec.md §9) as
`navcal calibrate`, and does what navcal's stepwise scheme does (docs/spec.md §4):

1. the starting internal model: the cubic pointing polynomial fitted (least squares) to the
   camera file's pinhole over the focal-plane grid (every 8 px plus the last row/column),
   on navcal's scaled monomials (1, u, v, uv, u², v², u²v, uv², u³, v³), u = x/hx, v = y/hy;
2. the external step: scipy.optimize.least_squares over (pitch, roll, yaw) of the residuals
   F = -u1/u3 - tx(s,l), G = -u2/u3 - ty(s,l), u = M(θ) A(q) v, M = Ry(p) Rx(r) Rz(y)ᵀ,
   with the analytic Jacobian and tight tolerances;
3. the internal step: numpy.linalg.lstsq of the measured tangents (-u1/u3, -u2/u3) on
   the monomials, the 20 coefficients in navcal's convention.

It times loading (numpy.loadtxt) and solving separately and, given navcal's output JSON,
prints the agreement. Output: one JSON object on stdout.

    python3 docs/bench/peer.py --obs obs.csv --camera camera.toml [--navcal calib.json]
"""

import argparse
import json
import sys
import time

try:
    import tomllib  # Python 3.11+
except ImportError:  # pragma: no cover
    tomllib = None

import numpy as np
from scipy.optimize import least_squares


def ry(p):
    s, c = np.sin(p), np.cos(p)
    return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])


def rx(r):
    s, c = np.sin(r), np.cos(r)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rz(y):
    s, c = np.sin(y), np.cos(y)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def dry(p):
    s, c = np.sin(p), np.cos(p)
    return np.array([[-s, 0, -c], [0, 0, 0], [c, 0, -s]])


def drx(r):
    s, c = np.sin(r), np.cos(r)
    return np.array([[0, 0, 0], [0, -s, -c], [0, c, -s]])


def drz(y):
    s, c = np.sin(y), np.cos(y)
    return np.array([[-s, -c, 0], [c, -s, 0], [0, 0, 0]])


def mounting(theta):
    p, r, y = theta
    return ry(p) @ rx(r) @ rz(y).T


def mounting_derivatives(theta):
    p, r, y = theta
    Y, X, Z = ry(p), rx(r), rz(y).T
    return [dry(p) @ X @ Z, Y @ drx(r) @ Z, Y @ X @ drz(y).T]


def monomials(s, l, width, height):
    hx, hy = (width - 1) / 2.0, (height - 1) / 2.0
    u, v = (s - hx) / hx, (l - hy) / hy
    uu, vv, uv = u * u, v * v, u * v
    return np.column_stack([np.ones_like(u), u, v, uv, uu, vv, uu * v, u * vv, uu * u, vv * v])


def load(path):
    with open(path, "r", encoding="utf-8") as f:
        header = [h.strip() for h in f.readline().lstrip("\ufeff").split(",")]
    want = ["q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg"]
    cols = [header.index(c) for c in want]
    data = np.loadtxt(path, delimiter=",", skiprows=1, usecols=cols, dtype=np.float64, ndmin=2)
    return {name: data[:, k] for k, name in enumerate(want)}


def star_adcs(d):
    """A(q) v for every row: A is the transpose of the quaternion's active rotation."""
    q = np.column_stack([d["q0"], d["q1"], d["q2"], d["q3"]])
    q /= np.linalg.norm(q, axis=1)[:, None]
    w, x, y, z = q.T
    ra, dec = np.radians(d["ra_deg"]), np.radians(d["dec_deg"])
    v = np.column_stack([np.cos(dec) * np.cos(ra), np.cos(dec) * np.sin(ra), np.sin(dec)])
    # R(q) rows; A v = R(q)^T v.
    r00, r01, r02 = 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)
    r10, r11, r12 = 2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)
    r20, r21, r22 = 2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)
    return np.column_stack(
        [
            r00 * v[:, 0] + r10 * v[:, 1] + r20 * v[:, 2],
            r01 * v[:, 0] + r11 * v[:, 1] + r21 * v[:, 2],
            r02 * v[:, 0] + r12 * v[:, 1] + r22 * v[:, 2],
        ]
    )


def start_polynomial(camera):
    det, internal = camera["detector"], camera["internal"]
    if internal.get("model") != "pinhole":
        raise SystemExit("peer.py handles a pinhole ground camera only")
    width, height, pitch = det["width"], det["height"], det["pixel_pitch_mm"]
    f_px = internal["focal_mm"] / pitch

    def axis(n):
        a = list(range(0, n, 8))
        if a[-1] != n - 1:
            a.append(n - 1)
        return np.array(a, dtype=float)

    ss, ll = np.meshgrid(axis(width), axis(height))
    s, l = ss.ravel(), ll.ravel()
    x, y = s - (width - 1) / 2.0, l - (height - 1) / 2.0
    t = np.column_stack([(x - internal["x0_px"]) / f_px, (y - internal["y0_px"]) / f_px])
    coef, *_ = np.linalg.lstsq(monomials(s, l, width, height), t, rcond=None)
    return coef  # 10 x 2: columns ax, ay


def solve(d, camera):
    width, height = camera["detector"]["width"], camera["detector"]["height"]
    w = star_adcs(d)
    mono = monomials(d["s"], d["l"], width, height)
    coef0 = start_polynomial(camera)
    t = mono @ coef0
    ext = camera["external"]
    theta0 = np.radians([ext["pitch_deg"], ext["roll_deg"], ext["yaw_deg"]])

    def residuals(theta):
        u = w @ mounting(theta).T
        return np.concatenate([-u[:, 0] / u[:, 2] - t[:, 0], -u[:, 1] / u[:, 2] - t[:, 1]])

    def jacobian(theta):
        u = w @ mounting(theta).T
        iz = 1.0 / u[:, 2]
        cols = []
        for dm in mounting_derivatives(theta):
            du = w @ dm.T
            cols.append(
                np.concatenate(
                    [
                        -(du[:, 0] - u[:, 0] * iz * du[:, 2]) * iz,
                        -(du[:, 1] - u[:, 1] * iz * du[:, 2]) * iz,
                    ]
                )
            )
        return np.column_stack(cols)

    fit = least_squares(
        residuals, theta0, jac=jacobian, method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15, x_scale="jac"
    )
    theta = fit.x
    u = w @ mounting(theta).T
    measured = np.column_stack([-u[:, 0] / u[:, 2], -u[:, 1] / u[:, 2]])
    coef, *_ = np.linalg.lstsq(mono, measured, rcond=None)
    return theta, coef, fit


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--obs", required=True)
    ap.add_argument("--camera", required=True)
    ap.add_argument("--navcal", help="navcal's calibration JSON to compare with")
    a = ap.parse_args()
    if tomllib is None:
        raise SystemExit("peer.py needs Python 3.11+ (tomllib)")
    with open(a.camera, "rb") as f:
        camera = tomllib.load(f)
    t0 = time.perf_counter()
    d = load(a.obs)
    t1 = time.perf_counter()
    theta, coef, fit = solve(d, camera)
    t2 = time.perf_counter()
    out = {
        "rows": int(len(d["s"])),
        "load_s": t1 - t0,
        "solve_s": t2 - t1,
        "total_s": t2 - t0,
        "external_deg": np.degrees(theta).tolist(),
        "ax": coef[:, 0].tolist(),
        "ay": coef[:, 1].tolist(),
        "nfev": int(fit.nfev),
        "numpy": np.__version__,
        "python": sys.version.split()[0],
    }
    if a.navcal:
        with open(a.navcal, "r", encoding="utf-8") as f:
            nav = json.load(f)
        e = nav["external"]
        nav_theta = np.array([e["pitch_deg"], e["roll_deg"], e["yaw_deg"]])
        nav_coef = np.column_stack([nav["internal"]["ax"], nav["internal"]["ay"]])
        out["max_rel_angles"] = float(np.max(np.abs(np.degrees(theta) - nav_theta) / np.abs(nav_theta)))
        out["max_rel_coefficients"] = float(np.max(np.abs(coef - nav_coef) / np.abs(nav_coef)))
        # Relative to each axis's largest coefficient (the focal term): near-zero terms
        # make the element-wise ratio above a measure of rounding, not of agreement.
        out["max_rel_coefficients_of_scale"] = float(
            np.max(np.abs(coef - nav_coef) / np.max(np.abs(nav_coef), axis=0))
        )
    print(json.dumps(out))


if __name__ == "__main__":
    main()

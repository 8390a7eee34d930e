"""The images front end (docs/spec.md §14.3–§14.5): :func:`extract` measures the stars of
star images as ``navcal extract`` does, :func:`identify` identifies them against a catalog as
``navcal identify`` does (with telemetry attitudes, or lost in space without), and its
observations go straight into :func:`navcal.calibrate` — the same engine as the CLI, so the
numbers are the CLI files' numbers.

Tables are dicts of numpy arrays (string columns as object arrays), or pandas DataFrames with
``as_pandas=True``.
"""

import os
import warnings

import numpy as np

import json

from navcal import _navcal, _options
from navcal._errors import InputError

__all__ = ["EXTRACT_OPTIONS", "IDENTIFY_OPTIONS", "Identification", "extract", "identify", "STARS_COLUMNS"]

# The stars file's columns (docs/spec.md §14.3), in its order.
STARS_COLUMNS = (
    "image", "file", "s", "l", "sigma_s", "sigma_l", "flux", "snr", "fwhm_px", "peak", "npix",
    "flags",
)
# What identify reads of a stars table (docs/spec.md §14.4).
_STARS_NUMBERS = ("s", "l", "sigma_s", "sigma_l", "flux", "snr")


def _table(cols, as_pandas):
    out = {k: np.asarray(v, dtype=object) if isinstance(v, list) else v for k, v in cols.items()}
    if as_pandas:
        import pandas as pd

        return pd.DataFrame(out)
    return out


def _camera_kw(camera):
    from navcal import _camera_args

    return {} if camera is None else _camera_args(camera)


EXTRACT_OPTIONS = tuple(json.loads(_navcal.extract_options()))
"""The extraction options, one schema (``navcal_images::extract::request``, docs/spec.md
§14.3): one dict per option with its ``name`` (the keyword of :func:`extract`), its ``flag``
(``navcal extract``'s), its ``default`` and its ``help``."""


@_options.takes_options(EXTRACT_OPTIONS, "Extraction options")
def extract(
    images,
    camera=None,
    *,
    skip_bad_images=False,
    as_pandas=False,
    **options,
):
    """The stars of star images, as ``navcal extract`` writes them (docs/spec.md §14.3).

    ``images``: an image file (FITS, TIFF or PNG, recognised by its first bytes), a directory
    (its image files in name order), a 2-D numpy array (uint8, uint16, float32 or float64:
    the raster as a file stores it, first index the row ``l``), or a list of these. Images
    are numbered from 0 in that order, as the CLI numbers its files. ``camera`` (a camera
    TOML path or dict): as ``--camera``, every image must have its detector's size and is
    read in its readout orientation; without one, images are taken as stored.

    The options are the CLI's flags (``psf_sigma_px`` is ``--psf-sigma-px`` …), same
    defaults and checks. Returns the stars file's columns (:data:`STARS_COLUMNS`: centroid
    ``s, l`` and its 1σ ``sigma_s, sigma_l`` in px, flux, SNR, …; ``file`` is the path, or
    ``<array N>``). A bad image raises :class:`navcal.InputError` with the CLI's message;
    with ``skip_bad_images=True`` it is skipped with a warning, as the CLI skips it.
    """
    if isinstance(images, (str, os.PathLike, np.ndarray)):
        images = [images]
    items, names = [], []
    for item in images:
        if isinstance(item, (str, os.PathLike)):
            for path in _navcal.list_images([os.fspath(item)]):
                items.append(os.fspath(path))
                names.append(os.fspath(path))
        else:
            items.append(item if not hasattr(item, "__array__") else np.asarray(item))
            names.append(f"<array {len(items) - 1}>")
    if not items:
        raise InputError("no images given")
    cols, skipped = _navcal.extract_images(
        items,
        names=names,
        options=_options.request("extract", options, EXTRACT_OPTIONS, "extraction"),
        skip_bad_images=skip_bad_images,
        **_camera_kw(camera),
    )
    for image, _, reason in skipped:
        warnings.warn(f"navcal: skipped image {image}: {reason}", stacklevel=2)
    return _table(cols, as_pandas)


def _strings(values):
    """A string column (a pandas NaN or None is the empty string, as an empty CSV field)."""
    return ["" if v is None or (isinstance(v, float) and v != v) else str(v) for v in values]


def _stars_columns(stars):
    if isinstance(stars, dict):
        items = list(stars.items())
    else:
        kind = type(stars).__module__.split(".")[0]
        if kind == "pandas":
            items = [(str(c), stars[c].to_numpy()) for c in stars.columns]
        elif kind == "pyarrow":
            items = [(n, c.to_numpy(zero_copy_only=False)) for n, c in zip(stars.schema.names, stars.columns)]
        else:
            raise InputError(
                f"stars of type {type(stars).__module__}.{type(stars).__name__}: give a stars "
                "file path, a dict of columns (as navcal.extract returns), a pandas DataFrame or "
                "a pyarrow Table"
            )
    cols = {}
    for name, values in items:
        if name == "image":
            a = np.asarray(values)
            cols[name] = np.ascontiguousarray(a if a.dtype == np.uint64 else a.astype(np.int64))
        elif name in _STARS_NUMBERS:
            cols[name] = np.ascontiguousarray(values, dtype=np.float64)
        elif name in ("file", "flags"):
            cols[name] = _strings(values)
        else:
            cols[name] = np.empty(0)  # unused, but keeps its place: errors count columns
    return cols


def _attitude_kw(attitude):
    if isinstance(attitude, (str, os.PathLike)):
        return {"attitude_path": os.fspath(attitude)}
    if isinstance(attitude, dict) and attitude and all(
        isinstance(k, (int, np.integer)) for k in attitude
    ):
        # {image: (q0, q1, q2, q3)}
        ids = list(attitude)
        q = np.asarray([attitude[k] for k in ids], dtype=np.float64).reshape(len(ids), 4)
        cols = {"image": [int(i) for i in ids]}
        cols.update({f"q{k}": q[:, k].tolist() for k in range(4)})
        return {"attitude_columns": cols, "attitude_origin": "<attitude dict>"}
    kind = type(attitude).__module__.split(".")[0]
    if isinstance(attitude, dict):
        cols, origin = dict(attitude), "<attitude dict>"
    elif kind == "pandas":
        cols, origin = {str(c): attitude[c].to_numpy() for c in attitude.columns}, "<attitude DataFrame>"
    else:
        raise InputError(
            f"attitude of type {type(attitude).__module__}.{type(attitude).__name__}: give an "
            "attitude file path, a dict/DataFrame of columns image, q0..q3, a dict "
            "{image: (q0, q1, q2, q3)}, or None (lost in space)"
        )
    out = {}
    for name in ("image", "q0", "q1", "q2", "q3"):
        if name in cols:
            a = np.asarray(cols[name])
            out[name] = [int(v) for v in a] if name == "image" else a.astype(np.float64).tolist()
    if "file" in cols:
        out["file"] = _strings(cols["file"])
    return {"attitude_columns": out, "attitude_origin": origin}


class Identification:
    """What :func:`identify` found.

    ``observations``: the observation file's columns (docs/spec.md §8.1: ``image, q0..q3, s,
    l, ra_deg, dec_deg, star_id, mag, sigma_s, sigma_l``), one row per identified star, ready
    for :func:`navcal.calibrate`. ``images``: one row per image, the report's columns
    (docs/spec.md §14.4: matches, correction in arcsec, residual RMS, ``status`` and the
    ``reason`` of a failure) at full precision; lost in space adds ``lis_status, fov_deg,
    false_match_probability, solve_ms, lis_matched, q0..q3`` (the solved attitude) and
    ``lis_failure``. ``common``: the common correction (``rotation_vector_arcsec`` in camera
    axes, ``images_agreeing``, ``images_solved``, ``mounting_deg``) or None;
    ``zero_point``, ``rejected_by_magnitude``; lost in space: ``fov_deg``, ``focal_px``.
    """

    def __init__(self, observations, images, info):
        self.observations = observations
        self.images = images
        self.info = info
        self.common = info.get("common")
        self.zero_point = info.get("zero_point")
        self.rejected_by_magnitude = info.get("rejected_by_magnitude")
        self.mode = info.get("mode")
        self.fov_deg = info.get("fov_deg")
        self.focal_px = info.get("focal_px")

    def __repr__(self):
        return (
            f"<navcal.Identification {self.info['identified_images']} of "
            f"{self.info['images']} images identified, {len(self.observations['s'])} stars of "
            f"{self.info['detections']} detections (prior {self.mode})>"
        )


IDENTIFY_OPTIONS = tuple(json.loads(_navcal.identify_options()))
"""The identification options, one schema (``navcal_images::identify::request``,
docs/spec.md §14.4): one dict per option with its ``name`` (the keyword of :func:`identify`),
its ``flag`` (``navcal identify``'s), its ``default`` and its ``help``."""


@_options.takes_options(IDENTIFY_OPTIONS, "Identification options")
def identify(
    stars,
    camera,
    catalog,
    attitude=None,
    *,
    catalog_format=None,
    lis_db=None,
    fov_deg=None,
    lis_mag_limit=7.0,
    false_match_threshold=1e-9,
    as_pandas=False,
    **options,
):
    """Identifies extracted stars, as ``navcal identify`` does (docs/spec.md §14.4–§14.5).

    ``stars``: a stars file path, or its columns (what :func:`extract` returns, a DataFrame,
    a pyarrow Table; ``image, s, l, sigma_s, sigma_l, flux, snr`` needed, ``file`` and
    ``flags`` read when given). ``camera``: the prior (camera TOML path or dict).
    ``catalog``: ``"synthetic[:SEED[:COUNT[:MAG_LIMIT]]]"`` or a catalog file
    (``catalog_format`` when it is not detected). ``attitude``: the telemetry attitudes — an
    attitude file path, a dict/DataFrame with columns ``image, q0..q3`` (``file``
    optional), or ``{image: (q0, q1, q2, q3)}`` — or None: each image is solved lost in
    space against ``lis_db`` (a ``navcal lis-db build`` file) or a database built in memory
    for ``fov_deg`` (``(MIN, MAX)`` or one value, degrees) to ``lis_mag_limit``.

    The options are the CLI's flags (``tolerance_px`` is ``--tolerance-px`` …), same defaults
    and checks. Returns an :class:`Identification`; raises
    :class:`navcal.InputError` (bad stars, attitudes, catalog, or no star identified) or
    :class:`navcal.ConfigError` (a bad option) with the CLI's messages.
    """
    kw = dict(
        catalog=str(catalog),
        catalog_format=catalog_format,
        options=_options.request("identify", options, IDENTIFY_OPTIONS, "identification"),
        lis_mag_limit=float(lis_mag_limit),
        false_match_threshold=float(false_match_threshold),
        **_camera_kw(camera),
    )
    if lis_db is not None:
        kw["lis_db"] = os.fspath(lis_db)
    if fov_deg is not None:
        lo, hi = (fov_deg, fov_deg) if np.isscalar(fov_deg) else fov_deg
        if not (0 < lo <= hi < float("inf")):
            from navcal._errors import ConfigError

            raise ConfigError(f"fov_deg {fov_deg!r}: need 0 < MIN <= MAX")
        kw["fov_deg"] = (float(lo), float(hi))
    if attitude is not None:
        kw.update(_attitude_kw(attitude))
    if isinstance(stars, (str, os.PathLike)):
        path = os.fspath(stars)
        kw.update(stars_path=path, stars_origin=path)
    else:
        kind = type(stars).__module__.split(".")[0]
        origin = {"pandas": "<stars DataFrame>", "pyarrow": "<stars pyarrow Table>"}.get(
            kind, "<stars dict>"
        )
        kw.update(stars_columns=_stars_columns(stars), stars_origin=origin)
    obs, images, info = _navcal.identify_stars(**kw)
    return Identification(_table(obs, as_pandas), _table(images, as_pandas), info)

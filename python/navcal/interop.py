"""Exchange formats (docs/interop.md): ``export`` writes a calibration as SPICE kernels, a FITS
WCS with SIP for one image, or OpenCV's camera matrix and distortion coefficients;
``import_solution`` reads another tool's solution (FITS WCS, astrometry.net ``.corr``, tetra3
JSON, SPICE kernels) into navcal's files. Both return the report ``navcal export`` /
``navcal import`` print, as a dict, and raise the CLI's errors as navcal exceptions."""

import json
import os

from navcal import _navcal


def _path(p):
    return os.fspath(p)


def export(
    calib,
    to,
    out,
    *,
    attitude=None,
    sip_order=None,
    max_error_px=None,
    allow_residual=False,
    frame_name=None,
    naif_id=None,
    spacecraft_frame=None,
    spacecraft_id=None,
):
    """Write the calibration file ``calib`` in format ``to`` (``"spice"``, ``"fits-wcs"``,
    ``"opencv"``) to ``out`` (a folder for spice). ``attitude`` (scalar first, inertial →
    ADCS) is needed for ``fits-wcs``. Returns the report: the files written and, for a fit,
    its residual in pixels (``sip`` or ``opencv``)."""
    q = None if attitude is None else [float(v) for v in attitude]
    text = _navcal.export_calibration(
        _path(calib),
        to,
        _path(out),
        attitude=q,
        sip_order=sip_order,
        max_error_px=max_error_px,
        allow_residual=allow_residual,
        frame_name=frame_name,
        naif_id=naif_id,
        spacecraft_frame=spacecraft_frame,
        spacecraft_id=spacecraft_id,
    )
    return json.loads(text)


def import_solution(
    source,
    inputs,
    out,
    *,
    camera=None,
    width=None,
    height=None,
    pixel_pitch_mm=None,
    attitude=None,
    wcs=None,
    degree=None,
    max_error_px=None,
    instrument_id=None,
    spacecraft_frame=None,
):
    """Read another tool's solution: ``source`` is ``"wcs"`` (a calibration), ``"corr"`` or
    ``"tetra3"`` (observations), ``"spice"`` (a camera file or calibration); ``inputs`` a path
    or a list of them. Returns the report of ``navcal import``."""
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    text = _navcal.import_solution(
        source,
        [_path(p) for p in inputs],
        _path(out),
        camera=None if camera is None else _path(camera),
        width=width,
        height=height,
        pixel_pitch_mm=pixel_pitch_mm,
        attitude=None if attitude is None else [float(v) for v in attitude],
        wcs=None if wcs is None else [_path(p) for p in wcs],
        degree=degree,
        max_error_px=max_error_px,
        instrument_id=instrument_id,
        spacecraft_frame=spacecraft_frame,
    )
    return json.loads(text)

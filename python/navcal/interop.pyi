import os
from typing import Any, Optional, Sequence, Union

_Path = Union[str, os.PathLike]

def export(
    calib: _Path,
    to: str,
    out: _Path,
    *,
    attitude: Optional[Sequence[float]] = ...,
    sip_order: Optional[int] = ...,
    max_error_px: Optional[float] = ...,
    allow_residual: bool = ...,
    frame_name: Optional[str] = ...,
    naif_id: Optional[int] = ...,
    spacecraft_frame: Optional[str] = ...,
    spacecraft_id: Optional[int] = ...,
) -> dict[str, Any]: ...
def import_solution(
    source: str,
    inputs: Union[_Path, Sequence[_Path]],
    out: _Path,
    *,
    camera: Optional[_Path] = ...,
    width: Optional[int] = ...,
    height: Optional[int] = ...,
    pixel_pitch_mm: Optional[float] = ...,
    attitude: Optional[Sequence[float]] = ...,
    wcs: Optional[Sequence[_Path]] = ...,
    degree: Optional[int] = ...,
    max_error_px: Optional[float] = ...,
    instrument_id: Optional[int] = ...,
    spacecraft_frame: Optional[str] = ...,
) -> dict[str, Any]: ...

"""Type stubs of navcal.images (see images.py for the docs)."""

import os
from typing import Any, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

PathLike = Union[str, os.PathLike[str]]
Camera = Union[PathLike, Mapping[str, Any]]
# A path (file or directory), a 2-D numpy array (uint8, uint16, float32, float64).
ImageLike = Union[PathLike, npt.NDArray[Any]]
# A dict of columns, or a pandas DataFrame with as_pandas=True.
Table = Any

STARS_COLUMNS: tuple[str, ...]
EXTRACT_OPTIONS: tuple[dict[str, Any], ...]
IDENTIFY_OPTIONS: tuple[dict[str, Any], ...]

def extract(
    images: Union[ImageLike, Sequence[ImageLike]],
    camera: Optional[Camera] = None,
    *,
    threshold_sigma: float = 5.0,
    min_area: int = 5,
    psf_sigma_px: float = 1.0,
    centroider: str = "psf",
    saturation: Optional[float] = None,
    gain: Optional[float] = None,
    read_noise: Optional[float] = None,
    background_tile: int = 64,
    skip_bad_images: bool = False,
    as_pandas: bool = False,
) -> Table: ...

class Identification:
    observations: Table
    images: Table
    info: dict[str, Any]
    common: Optional[dict[str, Any]]
    zero_point: Optional[float]
    rejected_by_magnitude: int
    mode: str
    fov_deg: Optional[float]
    focal_px: Optional[float]

def identify(
    stars: Union[PathLike, Table],
    camera: Camera,
    catalog: str,
    attitude: Union[PathLike, Table, Mapping[int, Sequence[float]], None] = None,
    *,
    catalog_format: Optional[str] = None,
    prior: str = "auto",
    mag_limit: float = 12.0,
    epoch: float = 2016.0,
    max_prior_error_deg: float = 0.6,
    tolerance_px: float = 3.0,
    min_stars: int = 4,
    max_mag_diff: float = 1.0,
    min_snr: float = 0.0,
    lis_db: Optional[PathLike] = None,
    fov_deg: Union[float, Tuple[float, float], None] = None,
    lis_mag_limit: float = 7.0,
    false_match_threshold: float = 1e-9,
    as_pandas: bool = False,
) -> Identification: ...

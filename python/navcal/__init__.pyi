"""Type stubs of navcal (see __init__.py for the docs)."""

import os
from typing import Any, Mapping, Optional, Sequence, Union

import numpy as np
import numpy.typing as npt

from navcal._errors import ConfigError as ConfigError
from navcal._errors import InputError as InputError
from navcal._errors import NavcalError as NavcalError
from navcal._errors import NotConverged as NotConverged
from navcal._errors import SolveError as SolveError

__version__: str
REQUIRED_COLUMNS: tuple[str, ...]
VELOCITY_COLUMNS: tuple[str, ...]
TIME_COLUMNS: tuple[str, ...]
SIGMA_COLUMNS: tuple[str, ...]

PathLike = Union[str, os.PathLike[str]]
# A pandas DataFrame, a pyarrow Table or RecordBatch, or a dict of arrays.
Observations = Union[PathLike, Mapping[str, npt.ArrayLike], Any]
Camera = Union[PathLike, Mapping[str, Any]]

def observation_columns(obs: Any) -> tuple[dict[str, np.ndarray], str]: ...

class Calibration:
    @classmethod
    def from_json(cls, text: str, origin: str = "<json>") -> "Calibration": ...
    @classmethod
    def read(cls, path: PathLike) -> "Calibration": ...
    def to_json(self) -> str: ...
    def write(self, path: PathLike) -> None: ...
    def los(
        self,
        s: npt.ArrayLike,
        l: npt.ArrayLike,
        frame: str = "adcs",
        q: Optional[npt.ArrayLike] = None,
        t: Optional[npt.ArrayLike] = None,
        temp_c: Optional[npt.ArrayLike] = None,
    ) -> npt.NDArray[np.float64]: ...
    @property
    def x(self) -> npt.NDArray[np.float64]: ...
    @property
    def parameters(self) -> list[str]: ...
    @property
    def dependence(self) -> Optional[dict[str, Any]]: ...
    @property
    def external(self) -> dict[str, float]: ...
    @property
    def internal(self) -> dict[str, Any]: ...
    @property
    def summary(self) -> list[dict[str, Any]]: ...
    @property
    def verdict(self) -> Optional[dict[str, Any]]: ...
    @property
    def formal(self) -> Optional[dict[str, Any]]: ...
    @property
    def screening(self) -> Optional[dict[str, Any]]: ...
    @property
    def flagged(self) -> list[dict[str, Any]]: ...
    @property
    def input(self) -> dict[str, Any]: ...
    @property
    def covariances(self) -> dict[str, tuple[list[str], npt.NDArray[np.float64]]]: ...
    @property
    def covariance(self) -> Optional[npt.NDArray[np.float64]]: ...
    @property
    def covariance_parameters(self) -> Optional[list[str]]: ...

# The calibration options (navcal.OPTIONS, the request's one schema); python/tests checks
# that these stubs list exactly its names.
OPTIONS: tuple[dict[str, Any], ...]

def calibrate(
    obs: Observations,
    camera: Camera,
    *,
    scheme: str = "stepwise",
    model: str = "polynomial",
    degree: Optional[int] = None,
    solver: str = "gauss-newton",
    centroid_sigma_px: Optional[float] = None,
    attitude_sigma_arcsec: Optional[float] = None,
    robust: Optional[str] = "none",
    robust_k: Optional[float] = None,
    fix: Union[str, Sequence[str]] = (),
    free: Union[str, Sequence[str]] = (),
    from_: Optional[PathLike] = None,
    threads: int = 0,
    skip_bad_rows: bool = False,
    spill: bool = True,
    allow_unconverged: bool = False,
    max_iterations: Optional[int] = None,
    centroid_sigma_from_file: bool = False,
) -> Calibration: ...

class Accumulator:
    def __init__(
        self,
        camera: Camera,
        calibration: Union[Calibration, str, None] = None,
        x: Optional[npt.ArrayLike] = None,
        stage: str = "external",
        *,
        scheme: str = "stepwise",
        model: str = "polynomial",
        degree: Optional[int] = None,
        centroid_sigma_px: Optional[float] = None,
        attitude_sigma_arcsec: Optional[float] = None,
        robust: Optional[str] = "none",
        robust_k: Optional[float] = None,
        fix: Union[str, Sequence[str]] = (),
        free: Union[str, Sequence[str]] = (),
        max_iterations: Optional[int] = None,
        centroid_sigma_from_file: bool = False,
    ) -> None: ...
    def fold(self, batch: Any, first_row: int = 0) -> "Accumulator": ...
    def merge(self, other: "Accumulator") -> "Accumulator": ...
    def empty(self) -> "Accumulator": ...
    def solve(self) -> dict[str, Any]: ...
    def step(self) -> "Accumulator": ...
    def at(self, x: npt.ArrayLike) -> "Accumulator": ...
    def next_stage(self, stage: str) -> "Accumulator": ...
    @property
    def x(self) -> npt.NDArray[np.float64]: ...
    @property
    def stage(self) -> str: ...
    @property
    def stages(self) -> list[str]: ...
    @property
    def pass_kind(self) -> str: ...
    @property
    def iteration(self) -> int: ...
    @property
    def max_iterations(self) -> int: ...
    @property
    def converged(self) -> Optional[str]: ...
    @property
    def robust_sigma(self) -> Optional[float]: ...
    @property
    def parameters(self) -> list[str]: ...
    @property
    def free_parameters(self) -> list[str]: ...
    @property
    def rows(self) -> int: ...
    def normal_matrix(self) -> npt.NDArray[np.float64]: ...
    def rhs(self) -> npt.NDArray[np.float64]: ...
    def to_bytes(self) -> bytes: ...
    @classmethod
    def from_bytes(cls, data: bytes) -> "Accumulator": ...

# The images front end (navcal/images.py, docs/spec.md §14).
from navcal.images import Identification as Identification
from navcal.images import extract as extract
from navcal.images import identify as identify

# Exchange formats (navcal/interop.py, docs/interop.md).
from navcal._errors import NotRepresentable as NotRepresentable
from navcal.interop import export as export
from navcal.interop import import_solution as import_solution

"""navcal: on-orbit geometric calibration of optical navigation cameras and star trackers.

The same engine as the ``navcal`` CLI (docs/spec.md): :func:`calibrate` runs the calibration
of ``navcal calibrate`` and returns a :class:`Calibration` whose JSON is the CLI's
(docs/spec.md §8.4); :class:`Calibration.los` back-projects pixels (eq. 13).

Observations (docs/spec.md §8.1 columns ``image, q0..q3, s, l, ra_deg, dec_deg`` and optional
``vx_kms, vy_kms, vz_kms``, and ``t``, ``temp_c`` for a camera whose parameters depend on
time and temperature, docs/spec.md §15) may be a path (CSV or Arrow IPC, as ``--obs``), a pandas
DataFrame, a pyarrow Table or RecordBatch, or a dict of numpy arrays. Float64 columns that
are contiguous (a numpy array, a pandas float64 column, a single-chunk pyarrow column
without nulls) are read in place; other columns are converted once (a copy). The validated
rows are then built into the solver's row type (one copy, 88 bytes a row).

:class:`Accumulator` is the streaming core: one pass of a calibration folded batch by batch
and merged, for engines that map-reduce the passes themselves (docs/python.md).
"""

import inspect
import json
import os

import numpy as np

from navcal import _navcal, _options
from navcal._errors import ConfigError, InputError, NavcalError, NotConverged, SolveError
from navcal._errors import NotRepresentable

__all__ = [
    "Accumulator",
    "Calibration",
    "OPTIONS",
    "ConfigError",
    "InputError",
    "NavcalError",
    "NotConverged",
    "SolveError",
    "calibrate",
    "observation_columns",
    # The images front end (navcal/images.py).
    "Identification",
    "extract",
    "identify",
    # Exchange formats (navcal/interop.py, docs/interop.md).
    "NotRepresentable",
    "export",
    "import_solution",
]
__version__ = _navcal.__version__


def __getattr__(name):
    # navcal.spark needs pyarrow (and pyspark to run): imported on first use only.
    if name == "spark":
        import importlib

        return importlib.import_module("navcal.spark")
    raise AttributeError(f"module 'navcal' has no attribute {name!r}")

REQUIRED_COLUMNS = ("image", "q0", "q1", "q2", "q3", "s", "l", "ra_deg", "dec_deg")
VELOCITY_COLUMNS = ("vx_kms", "vy_kms", "vz_kms")
# Read when present: what a parameter's dependence is evaluated at (docs/spec.md §15).
TIME_COLUMNS = ("t", "temp_c")
# Read when present: each row's centroid σ, px (``centroid_sigma_from_file``, docs/spec.md §8.1).
SIGMA_COLUMNS = ("sigma_s", "sigma_l")


def _column(values):
    """One column as a contiguous 1-D numpy array: float64 for numbers, int64/uint64 for
    ``image``; no copy when it already is one."""
    a = np.asarray(values)
    if a.dtype.kind in "iu":
        if a.dtype != np.uint64:
            a = a.astype(np.int64, copy=False)
    elif a.dtype != np.float64:
        a = a.astype(np.float64)
    return np.ascontiguousarray(a)


def observation_columns(obs):
    """``(columns, origin)``: the observation columns of a pandas DataFrame, a pyarrow Table
    or RecordBatch, or a dict of arrays, as a dict of numpy arrays in the given column order
    (the order column numbers in error messages count), and the name errors give the data."""
    cls = type(obs)
    kind = f"{cls.__module__.split('.')[0]}.{cls.__name__}"
    if isinstance(obs, dict):
        items, origin = list(obs.items()), "<dict>"
    elif kind.startswith("pandas."):
        items, origin = [(str(c), obs[c].to_numpy()) for c in obs.columns], "<DataFrame>"
    elif kind.startswith("pyarrow."):
        items = []
        for name, col in zip(obs.schema.names, obs.columns):
            # A ChunkedArray of one chunk without nulls converts without a copy.
            items.append((name, col.to_numpy()))
        origin = f"<pyarrow {cls.__name__}>"
    else:
        raise InputError(
            f"observations of type {cls.__module__}.{cls.__name__}: give a path, a pandas "
            "DataFrame, a pyarrow Table or RecordBatch, or a dict of numpy arrays"
        )
    used = set(REQUIRED_COLUMNS + VELOCITY_COLUMNS + TIME_COLUMNS + SIGMA_COLUMNS)
    # Every column keeps its place (error messages count columns), the unused ones as
    # empty placeholders that are never read.
    cols = {}
    for name, values in items:
        cols[name] = _column(values) if name in used else np.empty(0)
    return cols, origin


def _camera_args(camera):
    if isinstance(camera, dict):
        return {"camera_json": json.dumps(camera)}
    return {"camera_path": os.fspath(camera)}


def _camera_text(camera):
    """The camera file's text and the name errors give it (a dict becomes the TOML of its
    structure): what an accumulator or a Spark job carries, so whoever folds it needs no
    access to the file."""
    args = _camera_args(camera)
    if "camera_json" in args:
        return _navcal.camera_dict_to_toml(args["camera_json"]), "<camera dict>"
    path = args["camera_path"]
    try:
        with open(path, encoding="utf-8") as f:
            return f.read(), path
    except OSError as e:
        raise InputError(f"{path}: {e.strerror}") from None


class Calibration:
    """A calibration (docs/spec.md §8.4): the result of :func:`calibrate`, or read with
    :meth:`from_json` / :meth:`read`. Its JSON is the CLI's calibration file."""

    def __init__(self, core):
        self._core = core
        self._doc = json.loads(core.to_json())

    @classmethod
    def from_json(cls, text, origin="<json>"):
        """Parses calibration JSON text (errors name ``origin``, line and column)."""
        return cls(_navcal.CalibrationCore.from_json(text, origin))

    @classmethod
    def read(cls, path):
        """Reads a calibration file."""
        return cls(_navcal.CalibrationCore.read(os.fspath(path)))

    def to_json(self):
        """The calibration JSON text, as ``navcal calibrate --out`` writes it."""
        return self._core.to_json()

    def write(self, path):
        """Writes the calibration JSON to ``path``."""
        with open(path, "w", encoding="utf-8") as f:
            f.write(self.to_json())

    def los(self, s, l, frame="adcs", q=None, t=None, temp_c=None):
        """Unit lines of sight (n × 3) of pixels ``(s, l)`` (eq. 13): in the ADCS frame, or
        with ``frame="inertial"`` for the attitudes ``q`` (n × 4, scalar first).

        A calibration whose parameters depend on temperature and time (docs/spec.md §15,
        :attr:`dependence`) is evaluated at ``t`` (seconds) and ``temp_c`` (°C), each a
        scalar (every pixel) or n values, as ``navcal los --t/--temp-c`` (or the pixels
        file's columns) does; a condition the dependence needs and that is not given raises
        :class:`InputError`. A calibration without a dependence ignores them."""
        s = np.ascontiguousarray(np.atleast_1d(s), dtype=np.float64)
        l = np.ascontiguousarray(np.atleast_1d(l), dtype=np.float64)
        if q is not None:
            q = np.ascontiguousarray(np.atleast_2d(q), dtype=np.float64)

        def condition(v):
            if v is None:
                return None
            v = np.asarray(v, np.float64)
            if v.ndim == 0:
                v = np.broadcast_to(v, s.shape)
            return np.ascontiguousarray(v)

        return self._core.los(s, l, frame, q, condition(t), condition(temp_c))

    @property
    def external(self):
        """Mounting angles, degrees: ``{"pitch_deg", "roll_deg", "yaw_deg"}``."""
        return dict(self._doc["external"])

    @property
    def internal(self):
        """The internal model as the JSON has it (``model``, ``detector``, parameters)."""
        return dict(self._doc["internal"])

    @property
    def summary(self):
        """Per stage: termination, iterations, cost, residual rms, free parameters …"""
        return list(self._doc["stages"])

    @property
    def verdict(self):
        """``{"status": "converged" | "not_converged", "stage", "message"}``."""
        return self._doc.get("verdict")

    @property
    def formal(self):
        """The formal 1-σ of each estimated parameter (JSON units)."""
        return self._doc.get("formal")

    @property
    def screening(self):
        """The residual screening at the solution (rows beyond 5 robust σ)."""
        return self._doc.get("screening")

    @property
    def flagged(self):
        """Rows a robust loss down-weighted or that could not be evaluated."""
        return list(self._doc.get("flagged", []))

    @property
    def x(self):
        """The calibration as a parameter vector (numpy: mounting angles in radians, the
        internal parameters, the dependences' coefficients; names in :attr:`parameters`):
        the vector :class:`Accumulator` works with (``Accumulator(..., x=cal.x)``)."""
        return np.asarray(self._core.parameter_vector()[1])

    @property
    def parameters(self):
        """The names of :attr:`x`'s entries."""
        return list(self._core.parameter_vector()[0])

    @property
    def dependence(self):
        """The parameters' dependences on temperature and time (docs/spec.md §15):
        ``{"terms": {key: basis}, "coefficients": [{"name", "unit", "value"}, ...]}``, or
        None for constant parameters."""
        return self._doc.get("dependence")

    @property
    def input(self):
        """What was read: rows, images, skipped rows."""
        return dict(self._doc["input"])

    @property
    def covariances(self):
        """``{stage: (parameter names, covariance n × n)}`` of each solved stage, internal
        units (radians for the angles); empty for a calibration read from JSON."""
        return {stage: (names, cov) for stage, names, cov in self._core.covariances()}

    @property
    def covariance(self):
        """The last solved stage's covariance (numpy n × n; ``covariance_parameters`` names
        its rows), or None for a calibration read from JSON."""
        c = self._core.covariances()
        return c[-1][2] if c else None

    @property
    def covariance_parameters(self):
        """The parameter names of :attr:`covariance`'s rows and columns."""
        c = self._core.covariances()
        return c[-1][1] if c else None

    def __repr__(self):
        e = self.external
        return (
            f"<navcal.Calibration {self.internal['model']} pitch={e['pitch_deg']:.6f}° "
            f"roll={e['roll_deg']:.6f}° yaw={e['yaw_deg']:.6f}° "
            f"{(self.verdict or {}).get('status', '')}>"
        )


OPTIONS = tuple(json.loads(_navcal.calibration_options()))
"""The calibration options, the request's one schema (``navcal_pipeline::request``,
docs/spec.md §9): one dict per option with its ``name`` (the keyword here, the key of the
JSON the native core reads), its ``flag`` (``navcal calibrate``'s), its ``default`` and its
``help``, in the order of ``navcal calibrate --help``. :func:`calibrate`,
:class:`Accumulator` and :func:`navcal.spark.calibrate` take them as keyword arguments."""

_OPTION_NAMES = tuple(o["name"] for o in OPTIONS)


def _normalise_calibration(o):
    # ``robust=None`` is ``"none"``; ``fix``/``free`` are lists (a string is one selector).
    if "robust" in o and o["robust"] is None:
        o["robust"] = "none"
    for key in ("fix", "free"):
        if key in o:
            o[key] = [o[key]] if isinstance(o[key], str) else list(o[key])


def _request(where, options, exclude=()):
    """The calibration options as the JSON object the native core reads (see
    :func:`navcal._options.request`; the valid names are :data:`OPTIONS`)."""
    return _options.request(
        where, options, OPTIONS, "calibration", exclude, _normalise_calibration
    )


def _takes_options(exclude=()):
    """The calibration options' signature and docstring (:data:`OPTIONS`)."""
    return _options.takes_options(OPTIONS, "Calibration options", exclude)


@_takes_options()
def calibrate(
    obs,
    camera,
    *,
    from_=None,
    skip_bad_rows=False,
    spill=True,
    allow_unconverged=False,
    **options,
):
    """Calibrate a camera from identified stars, as ``navcal calibrate`` does (docs/spec.md
    §9: the options are its flags, same names, same defaults, same checks; :data:`OPTIONS`).

    ``obs``: a path (CSV or Arrow IPC), a pandas DataFrame, a pyarrow Table/RecordBatch or a
    dict of numpy arrays. ``camera``: a camera TOML path, or a dict of its structure.
    ``from_``: an earlier calibration file to start from. ``skip_bad_rows``, ``spill`` and
    ``allow_unconverged``: the CLI's ``--skip-bad-rows``, ``--no-spill`` (False) and
    ``--allow-unconverged``. With ``centroid_sigma_from_file`` each row is weighted by its
    own centroid σ, the columns ``sigma_s, sigma_l`` (px, as :func:`identify` gives them).

    A camera with a ``[dependence]`` (docs/spec.md §15: parameters as polynomials in
    temperature and time, or Fourier series in orbit phase) has its coefficients estimated
    with their base parameters; the observations then need the ``t``/``temp_c`` columns its
    terms use, and :attr:`Calibration.dependence` (the JSON's ``dependence``) holds them.

    Raises :class:`InputError` (bad data, naming file/line/column), :class:`ConfigError`,
    :class:`SolveError`, or :class:`NotConverged` (carrying the verdict and the result)
    unless ``allow_unconverged``; a keyword that is not an option is a TypeError.
    """
    kw = dict(
        options=_request("calibrate", options),
        skip_bad_rows=skip_bad_rows,
        spill=spill,
        allow_unconverged=allow_unconverged,
        **_camera_args(camera),
    )
    if from_ is not None:
        kw["from_path"] = os.fspath(from_)
    if isinstance(obs, (str, os.PathLike)):
        path = os.fspath(obs)
        core = _navcal.calibrate(obs_path=path, origin=path, **kw)
    else:
        cols, origin = observation_columns(obs)
        core = _navcal.calibrate(obs_columns=cols, origin=origin, **kw)
    return Calibration(core)


# What an accumulator has no use for: it steps Gauss-Newton, and the caller folds the batches.
_ACCUMULATOR_EXCLUDES = ("solver", "threads")


@_takes_options(exclude=_ACCUMULATOR_EXCLUDES)
class Accumulator:
    """One pass of one stage of a calibration, streamed, so a Dask, Ray or Spark user can
    map-reduce the calibration's passes: :meth:`fold` batches (a pyarrow RecordBatch/Table,
    a DataFrame or a dict of numpy arrays) into copies of the pass (:meth:`empty`),
    :meth:`merge` them (accumulators pickle, or :meth:`to_bytes`), then :meth:`step` gives
    the next pass. The arguments are :func:`calibrate`'s (robust losses, the per-image
    attitude term and a camera with a ``[dependence]`` included); the folds, merges and
    steps are those of :func:`calibrate`'s Gauss-Newton solver and of
    :func:`navcal.spark.calibrate`, stopping rule included, so a loop over the passes ends
    where ``navcal calibrate`` does (docs/python.md, "Map-reduce a pass yourself").

    A pass is a ``"normals"`` pass (the normal equations at :attr:`x`) or, under a robust
    loss, a ``"scale"`` pass (:attr:`pass_kind`): the residuals' robust scale at a new point,
    which weights the normals pass that follows. What the passes hand on (the robust scale,
    excluded rows, the iteration count, the cost history of the stopping rule) is carried by
    the accumulator :meth:`step` returns: always fold the next pass into copies of *that*
    accumulator. :attr:`converged` says when the stage is done (its :attr:`x` is the
    solution); :meth:`next_stage` starts the scheme's next stage there (:attr:`stages`).

    With ``attitude_sigma_arcsec`` every row of an image must be in one batch (the image's
    attitude error is eliminated from its rows together): a fold or a merge that would see an
    image a second time raises :class:`InputError` naming it.

    ``x`` (mounting angles in radians, the internal parameters, then the dependences'
    coefficients; names in :attr:`parameters`) defaults to the start point: the camera
    file's, or ``calibration``'s (its mounting and internal model, coefficients zero, as
    ``calibrate(from_=...)`` starts; ``x=calibration.x`` starts at its coefficients too).
    """

    def __init__(self, camera, calibration=None, x=None, stage="external", _core=None, **options):
        if _core is not None:
            self._core = _core
            return
        camera_toml, camera_origin = _camera_text(camera)
        from_json = None
        if calibration is not None:
            from_json = (
                calibration.to_json() if isinstance(calibration, Calibration) else calibration
            )
        self._core = _navcal.AccumulatorCore(
            camera_toml=camera_toml,
            camera_origin=camera_origin,
            from_json=from_json,
            x=None if x is None else [float(v) for v in x],
            stage=stage,
            options=_request("Accumulator", options, exclude=_ACCUMULATOR_EXCLUDES),
        )

    def fold(self, batch, first_row=0):
        """Folds a batch of observations into this pass; its rows are numbered (in errors
        and in the robust loss's lists) from ``first_row``: row ``i`` is line
        ``first_row + i + 2``, as in a CSV file of all the batches in order."""
        cols, origin = observation_columns(batch)
        self._core.fold(cols, origin, int(first_row))
        return self

    def merge(self, other):
        """Adds an accumulator of the same pass folded over other rows (raises
        :class:`ConfigError` for another pass, :class:`InputError` when both saw an image
        under the attitude term)."""
        self._core.merge(other._core)
        return self

    def empty(self):
        """This pass with nothing folded: what each batch of the pass is folded into."""
        return Accumulator(None, _core=self._core.empty())

    def solve(self):
        """The Gauss-Newton step of a folded normals pass, without moving on:
        ``{"step", "x", "scaled_step", "cost", "rows", "converged"}``: the step over the free
        parameters, the new parameter vector, the largest step in units of the parameters'
        scales, Σ w r², the residual rows, and whether the solver stops there."""
        step, x, size, cost, rows, converged = self._core.solve()
        return {
            "step": step,
            "x": x,
            "scaled_step": size,
            "cost": cost,
            "rows": rows,
            "converged": converged,
        }

    def step(self):
        """The next pass, empty (fold the data into copies of it): after a normals pass the
        next point's (its scale pass under a robust loss), after a scale pass the normals at
        the same point under the new scale."""
        return Accumulator(None, _core=self._core.step())

    def at(self, x):
        """This stage started again at ``x``, empty (the robust scale carried)."""
        return Accumulator(None, _core=self._core.at(np.ascontiguousarray(x, dtype=np.float64)))

    def next_stage(self, stage):
        """The first pass of stage ``stage`` of the same scheme at this point (as the scheme
        hands its iterate and robust scale from one stage to the next)."""
        return Accumulator(None, _core=self._core.next_stage(stage))

    @property
    def x(self):
        """The parameter point of this pass (numpy; names in :attr:`parameters`)."""
        return self._core.x

    @property
    def stage(self):
        return self._core.stage

    @property
    def stages(self):
        """The scheme's stages in order (names for :meth:`next_stage`)."""
        return self._core.stages

    @property
    def pass_kind(self):
        """``"normals"``, or ``"scale"`` (the robust loss's scale pass)."""
        return self._core.pass_kind

    @property
    def iteration(self):
        """Gauss-Newton iterations of this stage done so far."""
        return self._core.iteration

    @property
    def max_iterations(self):
        """The solver's iteration cap per stage (``calibrate`` stops a stage there, not
        converged)."""
        return self._core.max_iterations

    @property
    def converged(self):
        """Why the stage's solver stopped at :attr:`x` (a message, truthy), or None while
        it goes on."""
        return self._core.converged

    @property
    def robust_sigma(self):
        """The robust loss's scale in force (whitened units per row), or None."""
        return self._core.robust_sigma

    @property
    def parameters(self):
        return self._core.parameters

    @property
    def free_parameters(self):
        return self._core.free_parameters

    @property
    def rows(self):
        """Residual rows folded into this pass."""
        return self._core.rows

    def normal_matrix(self):
        return self._core.normal_matrix()

    def rhs(self):
        return self._core.rhs()

    def to_bytes(self):
        """The accumulator as bytes (exact; carries the calibration's request, the pass
        and its robust state)."""
        return self._core.to_bytes()

    @classmethod
    def from_bytes(cls, data):
        return cls(None, _core=_navcal.AccumulatorCore.from_bytes(data))

    def __reduce__(self):
        return (Accumulator.from_bytes, (self.to_bytes(),))


# The images front end (docs/spec.md §14): extract → identify → calibrate.
from navcal.images import Identification, extract, identify  # noqa: E402

# Exchange formats (docs/interop.md): SPICE, FITS WCS with SIP, OpenCV; other tools' solutions.
from navcal.interop import export, import_solution  # noqa: E402

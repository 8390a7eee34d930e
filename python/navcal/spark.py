"""navcal on Apache Spark (docs/distributed.md): :func:`calibrate` a camera from a Spark
DataFrame of observations (the columns of docs/spec.md §8.1) with the engine of
:func:`navcal.calibrate`.

The driver runs navcal's own scheme, solver and stopping rule; every pass over the data they
ask for is one Spark job: ``mapInArrow`` folds each partition into its normal equations (a
binary column of serialised bytes), ``treeReduce`` merges them, and the driver solves and
broadcasts the next parameter point. Only those accumulators cross the network (a few kB a
partition), never observations. A partition's fold is a pure function of its rows and the
broadcast task, so a retried task gives the same bytes.

What the options need of the partitioning:

* none (plain or robust least squares): rows of an image may be in any partition; the robust
  loss's scale is a histogram that merges exactly.
* ``attitude_sigma_arcsec`` (the per-image attitude term): every row of an image in one
  partition (``df.repartition("image")``). It is checked before the first pass: an image found
  in two partitions raises :class:`navcal.InputError` naming it. ``attitude_out`` (the CLI's
  ``--attitude-out``) needs it too: each partition recovers its images' corrections in one
  more pass, the driver collects them (12 numbers an image), writes the CLI's file through
  its writer and keeps them as ``Calibration.attitudes``.
* ``skip_bad_rows``: one more scan before the first pass counts and lists each partition's
  bad rows (numbered as below), reported as the CLI reports them (a warning, and the JSON's
  ``input.skipped``); every pass then folds the good rows only.
* ``centroid_sigma_from_file``: the ``sigma_s, sigma_l`` columns travel with the rows; each
  partition checks its rows have them before folding.

Rows are numbered (in errors, ``flagged`` and ``screening``) as in a file of the DataFrame's
rows in partition order: row ``i`` is line ``i + 2``.
"""

import time
import warnings

import numpy as np
import pyarrow as pa

from navcal import _navcal, _camera_text, _request, _takes_options, observation_columns
from navcal import (
    Calibration, InputError, REQUIRED_COLUMNS, SIGMA_COLUMNS, TIME_COLUMNS, VELOCITY_COLUMNS,
)

__all__ = ["calibrate"]

# Jobs parsed on this worker, by their bytes (a Python worker folds many tasks of one job).
_JOBS = {}


def _job(data):
    job = _JOBS.get(data)
    if job is None:
        _JOBS.clear()
        job = _JOBS[data] = _navcal.DistributedJob.from_bytes(data)
    return job


def _checksum(ids):
    """A fingerprint of a partition's image column (the sum of its ids and of their
    squares, wrapping): the same rows give the same number in every pass."""
    with np.errstate(over="ignore"):
        v = int(np.add.reduce(ids, dtype=np.uint64)) ^ (int(np.add.reduce(ids * ids, dtype=np.uint64)) << 1)
    return (v & 0xFFFFFFFFFFFFFFFF) - (1 << 63)


def _partition_batches(batches):
    """The partition's rows as one pyarrow Table, or None when it has none."""
    batches = [b for b in batches if b.num_rows > 0]
    if not batches:
        return None
    return pa.Table.from_batches(batches)


@_takes_options(exclude=("threads",))
def calibrate(
    df,
    camera,
    *,
    from_=None,
    allow_unconverged=False,
    skip_bad_rows=False,
    attitude_out=None,
    depth=2,
    origin="<Spark DataFrame>",
    _task_hook=None,
    **options,
):
    """Calibrate from a Spark DataFrame ``df`` as :func:`navcal.calibrate` does from the same
    rows (same arguments, same JSON to rounding: each pass's sums are merged in another order).

    ``centroid_sigma_from_file``, ``skip_bad_rows`` and ``attitude_out`` (a path: the
    attitude corrections CSV of docs/spec.md §8.7, written on the driver when the calibration
    succeeds; also ``Calibration.attitudes``, a dict of its columns) are the CLI's flags.
    ``depth`` is ``treeReduce``'s; ``origin`` names the data in the JSON and in errors.
    Returns a :class:`navcal.Calibration` whose ``passes`` says how many passes ran (one
    Spark job each, plus the first that counts rows) and ``spark`` what they cost
    (``partitions``, ``pass_seconds``, ``merged_bytes``).
    ``_task_hook(TaskContext)`` runs at the start of every partition's task (tests use it to
    fail a task once).
    """
    from pyspark import TaskContext  # noqa: F401 (pyspark is needed on the driver)

    camera_toml, camera_origin = _camera_text(camera)
    from_json = None
    if from_ is not None:
        from_json = Calibration.read(from_).to_json()
    job = _navcal.DistributedJob(
        camera_toml=camera_toml,
        camera_origin=camera_origin,
        from_json=from_json,
        # Each partition is one task's: the threads are Spark's.
        options=_request("spark.calibrate", options, exclude=("threads",)),
        skip_bad_rows=skip_bad_rows,
    )
    used = [
        c for c in df.columns
        if c in REQUIRED_COLUMNS + VELOCITY_COLUMNS + SIGMA_COLUMNS + TIME_COLUMNS
    ]
    missing = [c for c in REQUIRED_COLUMNS if c not in used]
    if missing:
        raise InputError(
            f"{origin}: missing required column{'s' if len(missing) > 1 else ''} "
            + ", ".join(f"`{c}`" for c in missing)
            + " (docs/spec.md §8.1)"
        )
    data = df.select(*used)
    sc = df.sparkSession.sparkContext
    job_bc = sc.broadcast(job.to_bytes())
    hook = _task_hook

    def part_origin(p):
        return f"{origin} partition {p}"

    # Pass 0: each partition's row count and images (the row numbering, the JSON's counts,
    # and the attitude term's check that no image spans two partitions).
    def scan(batches):
        from pyspark import TaskContext

        ctx = TaskContext.get()
        if hook is not None:
            hook(ctx)
        p = ctx.partitionId()
        table = _partition_batches(batches)
        if table is None:
            return
        # Counted here, validated by the first pass (which knows each row's number).
        ids = np.asarray(table.column("image").to_numpy(), np.uint64)
        yield pa.RecordBatch.from_pydict(
            {
                "part": pa.array([p], pa.int32()),
                "rows": pa.array([table.num_rows], pa.int64()),
                "images": pa.array([np.unique(ids).tobytes()], pa.binary()),
                "check": pa.array([_checksum(ids)], pa.int64()),
            }
        )

    found = data.mapInArrow(scan, "part int, rows long, images binary, check long").collect()
    found.sort(key=lambda r: r.part)
    first_row, total = {}, 0
    owner = {}
    shape = sorted((r.part, r.rows, r.check) for r in found)
    for r in found:
        first_row[r.part] = total
        total += r.rows
        for image in np.frombuffer(r.images, np.uint64).tolist():
            if image in owner and options.get("attitude_sigma_arcsec") is not None:
                raise InputError(
                    f"{origin}: image {image} has rows in partitions {owner[image]} and "
                    f"{r.part}; the per-image attitude term (attitude_sigma_arcsec) needs "
                    "every row of an image in one partition: pass "
                    'df.repartition("image") (or partition the data by image when writing it)'
                )
            owner.setdefault(image, r.part)
    if total == 0:
        raise InputError(f"{origin}: no observation rows")
    first_bc = sc.broadcast(first_row)
    skipped = []
    if skip_bad_rows:
        # Validated with each partition's row numbers: the good rows and images are what
        # the JSON counts, the bad ones are listed in partition order.
        def validate(batches):
            from pyspark import TaskContext

            p = TaskContext.get().partitionId()
            table = _partition_batches(batches)
            if table is None:
                return
            cols, _ = observation_columns(table)
            rows, images, bad = _job(job_bc.value).scan(cols, part_origin(p), first_bc.value[p])
            yield pa.RecordBatch.from_pydict(
                {
                    "part": pa.array([p], pa.int32()),
                    "rows": pa.array([rows], pa.int64()),
                    "images": pa.array([images], pa.binary()),
                    "skipped": pa.array([bad], pa.binary()),
                }
            )

        try:
            checked = data.mapInArrow(
                validate, "part int, rows long, images binary, skipped binary"
            ).collect()
        except Exception as e:
            raise _unwrap(e) from None
        checked.sort(key=lambda r: r.part)
        total = sum(r.rows for r in checked)
        if total == 0:
            raise InputError(f"{origin}: no observation rows (every row was bad and skipped)")
        good = set()
        for r in checked:
            good.update(np.frombuffer(r.images, np.uint64).tolist())
        owner = {i: owner[i] for i in good}
        skipped = [bytes(r.skipped) for r in checked]
    stats = {"partitions": len(found), "pass_seconds": [], "merged_bytes": []}

    def run_pass(task):
        started = time.perf_counter()
        task_bc = sc.broadcast(bytes(task))

        def fold(batches):
            from pyspark import TaskContext

            ctx = TaskContext.get()
            if hook is not None:
                hook(ctx)
            p = ctx.partitionId()
            table = _partition_batches(batches)
            if table is None:
                return
            cols, _ = observation_columns(table)
            if p not in first_bc.value:
                raise InputError(f"{origin}: partition {p} was empty in the first pass")
            out = _job(job_bc.value).fold(
                task_bc.value, cols, part_origin(p), first_bc.value[p]
            )
            ids = np.asarray(table.column("image").to_numpy(), np.uint64)
            yield pa.RecordBatch.from_pydict(
                {
                    "part": pa.array([p], pa.int32()),
                    "rows": pa.array([table.num_rows], pa.int64()),
                    "check": pa.array([_checksum(ids)], pa.int64()),
                    "acc": pa.array([out], pa.binary()),
                }
            )

        try:
            parts = data.mapInArrow(fold, "part int, rows long, check long, acc binary").rdd
            seen, merged = parts.map(lambda r: ([(r.part, r.rows, r.check)], bytes(r.acc))).treeReduce(
                lambda a, b: (a[0] + b[0], _navcal.merge_parts(a[1], b[1])), depth
            )
        finally:
            task_bc.unpersist()
        if sorted(seen) != shape:
            # Row numbers, and the attitude term's grouping, rest on the same partitions in
            # every pass: a plan that partitions differently each time it runs (a sampled
            # range partitioning, a non-deterministic source) would give a wrong answer.
            raise InputError(
                f"{origin}: the DataFrame's partitions changed between two passes (its plan is "
                "not deterministic, e.g. repartitionByRange samples again each time); "
                "persist it first (df.persist() or df.localCheckpoint()), or write it to "
                "Parquet and read that"
            )
        stats["pass_seconds"].append(time.perf_counter() - started)
        stats["merged_bytes"].append(len(merged))
        return merged

    try:
        core, passes, extras = _navcal.calibrate_distributed(
            job,
            run_pass,
            rows=total,
            images=len(owner),
            origin=origin,
            allow_unconverged=allow_unconverged,
            skipped=skipped,
            attitude_out=None if attitude_out is None else str(attitude_out),
        )
    except Exception as e:  # a Spark job's failure carries the executor's message
        raise _unwrap(e) from None
    finally:
        job_bc.unpersist()
        first_bc.unpersist()
    calib = Calibration(core)
    calib.passes = passes
    if extras["skipped_rows"]:
        # The CLI's --skip-bad-rows report (on its stderr): the count, then the rows.
        n = extras["skipped_rows"]
        lines = "\n".join(extras["skipped_report"])
        warnings.warn(
            f"navcal: skipped {n} bad row{'' if n == 1 else 's'} of {origin} (--skip-bad-rows):\n{lines}",
            stacklevel=2,
        )
    calib.attitudes = extras.get("attitudes")
    # What each pass cost: wall seconds, and the size of the merged accumulator (each
    # partition sends one of about that size: the bytes a pass moves over the network).
    calib.spark = stats
    return calib


def _unwrap(e):
    """A navcal error raised in an executor reaches the driver inside Spark's exception; it
    is raised again as itself (same class, same message)."""
    from navcal import _errors

    if isinstance(e, _errors.NavcalError):
        return e
    text = str(e)
    for name in ("InputError", "ConfigError", "SolveError", "NavcalError"):
        marker = f"navcal._errors.{name}: "
        at = text.rfind(marker)
        if at >= 0:
            message = text[at + len(marker):].split("\n")[0]
            return getattr(_errors, name)(message)
    return e

"""navcal.spark on this machine: time per pass and bytes moved per pass against the CLI
(docs/distributed.md "Measured scaling").

    python python/bench/spark_scaling.py NAVCAL_BIN WORK_DIR ROWS [ROWS ...]

For each ROWS: `navcal bench --generate` writes the seeded observations (the benchmark's data:
seed 6, 10 stars an image) as CSV, pyarrow streams them into Parquet (as a data lake would hold
them: Int64 image ids, Snappy, row groups of 2^20 rows) and the CSV is deleted. Above 10^7 rows
the data are written in blocks of 10^7 rows with seeds 6, 7, 8, ... (image ids offset by 10^7
a block), so the CSV on disk never exceeds one block (1.6 GB); the CLI calibrates the Parquet
file with 1 and 2 threads,
then navcal.spark.calibrate reads the same file with spark.read.parquet on local[1] and
local[2]. Prints one Markdown table row per case. Needs the
release CLI and `maturin develop --release` for representative times; PYSPARK_PYTHON is set to
this interpreter.
"""

import json
import os
import subprocess
import sys
import time

import navcal
import navcal.spark


def cli(exe, camera, obs, threads, out):
    t = time.perf_counter()
    subprocess.run(
        [exe, "calibrate", "--camera", camera, "--obs", obs, "--out", out, "--threads", str(threads)],
        check=True, capture_output=True,
    )
    wall = time.perf_counter() - t
    doc = json.load(open(out))
    passes = sum(s["summary"]["passes"] for s in doc["stages"])
    return wall, passes, doc


BLOCK_ROWS = 10**7


def csv_to_parquet(csv, parquet, writer, image_offset):
    """Streams the CSV into Parquet batch by batch (memory stays flat at any size), appending
    to `writer` (opened on the first call) with `image_offset` added to the image ids."""
    import pyarrow as pa
    import pyarrow.compute as pc
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    reader = pacsv.open_csv(csv, read_options=pacsv.ReadOptions(block_size=64 << 20))
    pending, n = [], 0

    def flush():
        t = pa.Table.from_batches(pending)
        i = t.schema.get_field_index("image")
        t = t.set_column(i, "image", pc.add(t.column(i), pa.scalar(image_offset, pa.int64())))
        writer.write_table(t, row_group_size=1 << 20)

    for batch in reader:
        writer = writer or pq.ParquetWriter(parquet, batch.schema, compression="snappy")
        pending.append(batch)
        n += batch.num_rows
        if n >= 1 << 20:
            flush()
            pending, n = [], 0
    if pending:
        flush()
    return writer


def main():
    exe, work = sys.argv[1], sys.argv[2]
    sizes = [int(float(n)) for n in sys.argv[3:]]
    os.environ["PYSPARK_PYTHON"] = sys.executable
    from pyspark.sql import SparkSession

    print("| rows | run | wall s | passes | s / pass | accumulator bytes / partition / pass | partitions | max rel. diff vs CLI |")
    print("|---|---|---|---|---|---|---|---|")
    for rows in sizes:
        d = os.path.join(work, f"rows-{rows}")
        os.makedirs(d, exist_ok=True)
        camera, csv, parquet = (
            os.path.join(d, n) for n in ("camera.toml", "obs.csv", "obs.parquet")
        )
        if not os.path.exists(parquet):
            block = min(rows, BLOCK_ROWS)
            writer, part = None, parquet + ".part"  # renamed when whole: a killed run leaves no "done" file
            for k in range(rows // block):
                subprocess.run([exe, "bench", "--generate", d, "--rows", str(block), "--seed", str(6 + k)],
                               check=True, capture_output=True)
                writer = csv_to_parquet(csv, part, writer, image_offset=k * BLOCK_ROWS)
                os.remove(csv)
            writer.close()
            os.rename(part, parquet)
        ref = None
        for threads in (1, 2):
            wall, passes, doc = cli(exe, camera, parquet, threads, os.path.join(d, "cli.json"))
            ref = ref or doc
            print(f"| {rows:.0e} | CLI --threads {threads} | {wall:.2f} | {passes} (+2 screening) | "
                  f"{wall / (passes + 2):.3f} | — | — | — |", flush=True)
        for master in ("local[1]", "local[2]"):
            spark = (
                SparkSession.builder.master(master).appName("navcal-scaling")
                .config("spark.ui.enabled", "false")
                .config("spark.driver.memory", "2g")
                .getOrCreate()
            )
            spark.sparkContext.setLogLevel("ERROR")
            df = spark.read.parquet(parquet)
            t = time.perf_counter()
            c = navcal.spark.calibrate(df, camera, origin=parquet)
            wall = time.perf_counter() - t
            s = c.spark
            per = sum(s["pass_seconds"]) / len(s["pass_seconds"])
            doc = json.loads(c.to_json())
            diff = max(
                abs(doc["external"][k] - ref["external"][k]) / abs(ref["external"][k])
                for k in ref["external"]
            )
            print(f"| {rows:.0e} | Spark {master} | {wall:.2f} | {c.passes} (+1 count) | {per:.3f} | "
                  f"{max(s['merged_bytes'])} | {s['partitions']} | {diff:.1e} |", flush=True)
            spark.stop()


if __name__ == "__main__":
    main()

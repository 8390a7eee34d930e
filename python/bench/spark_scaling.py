"""navcal.spark on this machine: time per pass and bytes moved per pass against the CLI
(docs/distributed.md "Measured scaling").

    python python/bench/spark_scaling.py NAVCAL_BIN WORK_DIR ROWS [ROWS ...]

For each ROWS: `navcal bench --generate` writes the seeded observations (the benchmark's data:
seed 6, 10 stars an image), pyarrow writes them as Parquet (as a data lake would hold them:
Int64 image ids, Snappy) and `navcal convert` as Arrow IPC; the CLI calibrates the Arrow file
with 1 and 2 threads, then navcal.spark.calibrate reads the Parquet file with
spark.read.parquet on local[1] and local[2]. Prints one Markdown table row per case. Needs the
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
        camera, csv, parquet, arrow = (
            os.path.join(d, n) for n in ("camera.toml", "obs.csv", "obs.parquet", "obs.arrow")
        )
        if not os.path.exists(parquet):
            import pyarrow.csv as pacsv
            import pyarrow.parquet as pq

            subprocess.run([exe, "bench", "--generate", d, "--rows", str(rows)], check=True, capture_output=True)
            subprocess.run([exe, "convert", csv, arrow], check=True, capture_output=True)
            pq.write_table(pacsv.read_csv(csv), parquet, row_group_size=1 << 20)
            os.remove(csv)
        ref = None
        for threads in (1, 2):
            wall, passes, doc = cli(exe, camera, arrow, threads, os.path.join(d, "cli.json"))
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

"""What calling navcal from Python adds to a calibration (docs/benchmarks.md "Python").

    python python/bench/calibrate_overhead.py DATA_DIR NAVCAL_BIN [REPEATS]

DATA_DIR holds obs.csv and camera.toml (`navcal bench --generate DATA_DIR --rows 1000000`);
obs.arrow is made from it with `navcal convert`. Each case runs REPEATS times and keeps the
fastest wall clock (the host's speed varies from minute to minute); the CLI's time is the
whole child process (start, read, solve, write).
"""

import os
import subprocess
import sys
import time

import pandas as pd

import navcal


def best(f, repeats):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main():
    data, exe = sys.argv[1], sys.argv[2]
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 5
    csv, cam = os.path.join(data, "obs.csv"), os.path.join(data, "camera.toml")
    arrow = os.path.join(data, "obs.arrow")
    if not os.path.exists(arrow):
        subprocess.run([exe, "convert", csv, arrow], check=True, capture_output=True)
    out = os.path.join(data, "calib.json")

    def cli(obs, threads):
        subprocess.run(
            [exe, "calibrate", "--camera", cam, "--obs", obs, "--out", out, "--threads", str(threads)],
            check=True, capture_output=True,
        )

    t = time.perf_counter()
    df = pd.read_csv(csv)
    read_df = time.perf_counter() - t
    print(f"rows {len(df)}; pandas.read_csv {read_df:.3f} s (not counted below)")
    for threads in (1, 2):
        rows = [
            ("CLI, CSV", best(lambda: cli(csv, threads), repeats)),
            ("Python, CSV path", best(lambda: navcal.calibrate(csv, cam, threads=threads), repeats)),
            ("CLI, Arrow", best(lambda: cli(arrow, threads), repeats)),
            ("Python, Arrow path", best(lambda: navcal.calibrate(arrow, cam, threads=threads), repeats)),
            ("Python, DataFrame", best(lambda: navcal.calibrate(df, cam, threads=threads), repeats)),
        ]
        for name, secs in rows:
            print(f"threads {threads}: {name:20s} {secs:.3f} s")


if __name__ == "__main__":
    main()

"""The cedar-solve side of `navcal bench lis` (docs/benchmarks.md, "Lost in space").

Reads the centroids navcal wrote (JSON: width, height, and per image its centroids as
[y, x] pixel pairs, brightest first), solves each with cedar-solve's `solve_from_centroids`
and its default database (Hipparcos to magnitude 8, fields 10-30 deg), and prints one JSON line
per image: solved, ra/dec/roll/fov (degrees), and t_solve_ms (cedar's own T_solve) and
wall_ms (around the call).

Runs in its own venv (cedar-solve pins numpy 1.26):
    python3 -m venv target/cedar-venv && target/cedar-venv/bin/pip install cedar-solve
"""

import json
import logging
import sys
import time

import numpy as np
import tetra3


def main():
    data = json.load(open(sys.argv[1]))
    logging.disable(logging.INFO)
    t3 = tetra3.Tetra3()  # the default database
    size = (data["height"], data["width"])
    kwargs = {}
    if data.get("fov_estimate") is not None:
        kwargs["fov_estimate"] = data["fov_estimate"]
        kwargs["fov_max_error"] = data["fov_max_error"]
    for img in data["images"]:
        c = np.array(img["centroids"], dtype=float).reshape(-1, 2)
        t0 = time.perf_counter()
        r = t3.solve_from_centroids(c, size, **kwargs)
        wall = (time.perf_counter() - t0) * 1e3
        out = {"solved": r.get("RA") is not None, "wall_ms": wall,
               "t_solve_ms": r.get("T_solve")}
        if out["solved"]:
            out.update(ra=r["RA"], dec=r["Dec"], roll=r["Roll"], fov=r["FOV"],
                       prob=r.get("Prob"), matches=r.get("Matches"))
        print(json.dumps(out), flush=True)


if __name__ == "__main__":
    main()

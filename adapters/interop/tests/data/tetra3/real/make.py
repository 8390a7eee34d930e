#!/usr/bin/env python3
"""Regenerate the real cedar-solve solutions in this directory.

    python3 -m venv /work/cedar-venv
    /work/cedar-venv/bin/pip install cedar-solve==0.5.1
    /work/cedar-venv/bin/python adapters/interop/tests/data/tetra3/real/make.py

(run from the workspace root). Each image of adapters/images/tests/data/real/ is centroided by
tetra3's own `get_centroids_from_image` (default settings) and solved by `solve_from_centroids`
against the default database that ships with cedar-solve, with `return_matches=True`; the
solution dictionary is written as `<image>.json` with `json.dump` (numpy values turned into
plain lists and numbers; nothing renamed, nothing dropped but the absent `visual`).
"""
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

import tetra3

HERE = Path(__file__).resolve().parent
IMAGES = HERE.parents[4] / "images" / "tests" / "data" / "real"
FRAMES = ["Alt40_Azi-135", "Alt60_Azi-135"]


def plain(v):
    """numpy values as JSON values (lists, floats, ints)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if isinstance(v, dict):
        return {k: plain(x) for k, x in v.items()}
    return v


def main():
    t3 = tetra3.Tetra3()  # load_database='default_database'
    props = t3.database_properties
    print("database:", {k: plain(props[k]) for k in
                        ("star_catalog", "max_fov", "min_fov", "epoch_equinox",
                         "epoch_proper_motion", "star_max_magnitude") if k in props},
          file=sys.stderr)
    for name in FRAMES:
        with Image.open(IMAGES / f"{name}.tiff") as img:
            image = np.asarray(img, dtype=np.float32)
        centroids = tetra3.get_centroids_from_image(image)
        sol = t3.solve_from_centroids(centroids, size=image.shape[:2],
                                      fov_estimate=11.4, fov_max_error=1.0,
                                      return_matches=True)
        sol.pop("visual", None)
        sol = plain(sol)
        if sol.get("RA") is None:
            sys.exit(f"{name}: not solved: status {sol.get('status')}")
        (HERE / f"{name}.json").write_text(json.dumps(sol, indent=1) + "\n")
        print(f"{name}: {len(centroids)} centroids, {sol['Matches']} matches, "
              f"RA {sol['RA']:.6f} Dec {sol['Dec']:.6f} Roll {sol['Roll']:.6f} "
              f"FOV {sol['FOV']:.6f} k {sol['distortion']} RMSE {sol['RMSE']:.3f}\"",
              file=sys.stderr)


if __name__ == "__main__":
    main()

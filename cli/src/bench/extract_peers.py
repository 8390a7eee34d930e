"""Peers of `navcal bench extract`: SEP and photutils' DAOStarFinder on the frames navcal
rendered (docs/benchmarks.md "Star extraction"). The navcal binary embeds this script and
runs it in a subprocess; it reads every FITS frame first (astropy, not timed), then times
only each tool's extraction calls, frame by frame, and prints one JSON object.

    python extract_peers.py --tool sep|photutils --frames DIR --sigma-px S --threshold K --reps R

Timing: `time.process_time()` (CPU time of this process) and `time.perf_counter()` (wall)
around the extraction calls alone, the best of R repetitions of the whole batch; Python's
start-up, the imports and the file reading are not timed.
"""

import argparse
import json
import os
import sys
import time

# One core, as navcal's single-thread figures: no hidden BLAS/OpenMP threads.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402
from astropy.io import fits  # noqa: E402


def load_frames(directory):
    names = sorted(n for n in os.listdir(directory) if n.endswith(".fits"))
    frames = []
    for n in names:
        with fits.open(os.path.join(directory, n)) as hdul:
            # Native byte order float32: SEP needs it, and the conversion is not the
            # tools' work.
            frames.append(np.ascontiguousarray(hdul[0].data, dtype=np.float32))
    return names, frames


def gaussian_kernel(sigma):
    """The matched filter navcal uses: a normalised Gaussian of the PSF's σ, radius ⌈2.5σ⌉."""
    r = int(np.ceil(2.5 * sigma))
    x = np.arange(-r, r + 1, dtype=np.float64)
    g = np.exp(-(x * x) / (2.0 * sigma * sigma))
    k = np.outer(g, g)
    return (k / k.sum()).astype(np.float32)


def run_sep(frames, sigma, threshold, reps):
    import sep

    kernel = gaussian_kernel(sigma)
    # With a scalar err, SEP compares the convolved image with thresh·err, err the noise
    # of a raw pixel; the convolved noise is err·√Σk². Scaling thresh by √Σk² makes it the
    # same k·σ of the filtered noise as navcal's --threshold-sigma (with thresh = k alone it
    # would be ≈ 4× higher, and SEP would miss most stars at SNR 10–30).
    knorm = float(np.sqrt((kernel.astype(np.float64) ** 2).sum()))
    thresh = threshold * knorm

    def detect(data):
        bkg = sep.Background(data, bw=64, bh=64, fw=3, fh=3)
        sub = data - bkg
        objs = sep.extract(
            sub, thresh, err=bkg.globalrms, minarea=5, filter_kernel=kernel,
        )
        return bkg, sub, objs

    def full(data):
        bkg, sub, objs = detect(data)
        # SExtractor's windowed centroid (XWIN_IMAGE), the centroid SEP recommends.
        x, y, _ = sep.winpos(sub, objs["x"], objs["y"], sigma)
        return np.column_stack([x, y])

    best = {}
    out = None
    for name, fn in (("detect", detect), ("full", full)):
        cpu, wall = float("inf"), float("inf")
        for _ in range(reps):
            c0, w0 = time.process_time(), time.perf_counter()
            res = [fn(f) for f in frames]
            c1, w1 = time.process_time(), time.perf_counter()
            cpu, wall = min(cpu, c1 - c0), min(wall, w1 - w0)
        best[name] = (cpu, wall)
        if name == "full":
            out = [r.tolist() for r in res]
    settings = (
        f"sep {sep.__version__}: Background(bw=bh=64, fw=fh=3), extract(thresh={threshold:g}·√Σk² "
        f"= {thresh:.3f}, err=globalrms, i.e. {threshold:g}σ of the filtered noise; minarea=5, "
        f"filter_kernel = Gaussian σ {sigma:g} px, radius ⌈2.5σ⌉; deblend defaults), "
        f"winpos(sig={sigma:g})"
    )
    return best, out, settings


def run_photutils(frames, sigma, threshold, reps):
    import photutils
    from astropy.stats import SigmaClip
    from photutils.background import Background2D, SExtractorBackground
    from photutils.detection import DAOStarFinder

    fwhm = 2.354820045 * sigma

    def full(data):
        bkg = Background2D(
            data, (64, 64), filter_size=(3, 3), sigma_clip=SigmaClip(sigma=3.0),
            bkg_estimator=SExtractorBackground(),
        )
        finder = DAOStarFinder(fwhm=fwhm, threshold=threshold * bkg.background_rms_median)
        t = finder(data - bkg.background)
        if t is None:
            return np.zeros((0, 2))
        # photutils 3 renamed the columns (x_centroid); 2.x has only xcentroid.
        xs, ys = ("x_centroid", "y_centroid") if "x_centroid" in t.colnames else (
            "xcentroid", "ycentroid")
        return np.column_stack([np.asarray(t[xs]), np.asarray(t[ys])])

    cpu, wall = float("inf"), float("inf")
    res = None
    for _ in range(reps):
        c0, w0 = time.process_time(), time.perf_counter()
        res = [full(f) for f in frames]
        c1, w1 = time.process_time(), time.perf_counter()
        cpu, wall = min(cpu, c1 - c0), min(wall, w1 - w0)
    settings = (
        f"photutils {photutils.__version__}: Background2D(64×64, filter 3×3, σ-clip 3, "
        f"SExtractorBackground), DAOStarFinder(fwhm={fwhm:.3f}, threshold={threshold:g}× "
        f"background_rms_median, which it scales by its kernel's relerr: {threshold:g}σ of the "
        f"filtered noise; default sharpness/roundness limits)"
    )
    # DAOStarFinder detects and centroids in one call: detection path = whole extraction.
    return {"detect": (cpu, wall), "full": (cpu, wall)}, [r.tolist() for r in res], settings


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--tool", required=True, choices=["sep", "photutils"])
    p.add_argument("--frames", required=True)
    p.add_argument("--sigma-px", type=float, required=True)
    p.add_argument("--threshold", type=float, required=True)
    p.add_argument("--reps", type=int, default=1)
    a = p.parse_args()
    names, frames = load_frames(a.frames)
    if not frames:
        sys.exit(f"no FITS frames in {a.frames}")
    run = run_sep if a.tool == "sep" else run_photutils
    best, positions, settings = run(frames, a.sigma_px, a.threshold, max(1, a.reps))
    json.dump(
        {
            "tool": a.tool,
            "settings": settings,
            "frames": names,
            "detect_cpu_s": best["detect"][0],
            "detect_wall_s": best["detect"][1],
            "full_cpu_s": best["full"][0],
            "full_wall_s": best["full"][1],
            "positions": positions,
        },
        sys.stdout,
    )


if __name__ == "__main__":
    main()

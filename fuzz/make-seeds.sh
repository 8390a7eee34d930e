#!/usr/bin/env bash
# Writes the seed corpora of fuzz/seeds/ from the files navcal itself writes (docs/fuzzing.md):
# a small simulation (observations, camera, truth, scenario), a drifting one (a camera with a
# [dependence]), calibrations of both, attitude corrections, observation slices converted to
# Arrow IPC and Parquet, rendered images in FITS, TIFF and PNG with their attitude file (and a
# JPEG and a BMP sky written by a test of the decoders), the
# stars file `extract` writes of them, and a lost-in-space database; and the built-in
# calibrations of the pixels target (fuzz/targets/data/). Every file is cut small (a few rows,
# 64 x 48 images): a seed is a start for mutations, not a test of scale.
#   fuzz/make-seeds.sh [NAVCAL]     (default: target/debug/navcal of this checkout)
# The catalog seeds come from fuzz/make-catalog-seeds.py, the configs from docs/experiments.
set -euo pipefail
cd "$(dirname "$0")"
NAVCAL=${1:-../target/debug/navcal}
NAVCAL=$(realpath "$NAVCAL")
W=$(mktemp -d)
trap 'rm -rf "$W"' EXIT
S=seeds
nav() { "$NAVCAL" --quiet "$@" 2>>"$W/log" || { cat "$W/log" >&2; exit 1; }; }
put() { mkdir -p "$S/$1"; cp "$2" "$S/$1/$3"; }

# A small simulation of the paper's camera and a drifting one.
cat > "$W/scenario.toml" <<'EOF'
seed = 5
images = 60
[check]
images = 2
EOF
nav simulate "$W/scenario.toml" --out "$W/sim"
cat > "$W/thermal.toml" <<'EOF'
seed = 6
images = 120
[check]
images = 2
[drift]
image_interval_s = 60.0
orbit_period_s = 5400.0
temp_mean_c = 20.0
temp_amplitude_k = 10.0
focal_um_per_k = 200.0
mounting_amplitude_arcsec = [20.0, 15.0, 10.0]
mounting_phase_deg = [30.0, -60.0, 120.0]
EOF
nav simulate "$W/thermal.toml" --out "$W/thermal"

head -31 "$W/sim/obs.csv" > "$W/obs-30.csv"
head -21 "$W/thermal/obs.csv" > "$W/obs-t-temp-20.csv"
put obs_csv "$W/obs-30.csv" sim-30-rows.csv
put obs_csv "$W/obs-t-temp-20.csv" drift-20-rows.csv
nav convert "$W/obs-30.csv" "$W/obs-30.arrow"
nav convert "$W/obs-t-temp-20.csv" "$W/obs-t-temp-20.arrow"
nav convert "$W/obs-30.csv" "$W/obs-30.parquet"
nav convert "$W/obs-t-temp-20.csv" "$W/obs-t-temp-20.parquet"
put obs_arrow "$W/obs-30.arrow" sim-30-rows.arrow
put obs_arrow "$W/obs-t-temp-20.arrow" drift-20-rows.arrow
put obs_parquet "$W/obs-30.parquet" sim-30-rows.parquet
put obs_parquet "$W/obs-t-temp-20.parquet" drift-20-rows.parquet

put camera_toml "$W/sim/camera.toml" sim-camera.toml
put camera_toml "$W/thermal/camera.toml" drift-camera.toml
put scenario_toml "$W/sim/scenario.toml" sim-scenario.toml
put scenario_toml "$W/thermal/scenario.toml" drift-scenario.toml
put truth_json "$W/sim/truth.json" sim-truth.json

nav calibrate --camera "$W/sim/camera.toml" --obs "$W/sim/obs.csv" --out "$W/calib.json" \
    --attitude-sigma-arcsec 3 --attitude-out "$W/attitude-corrections.csv"
nav calibrate --camera "$W/thermal/camera.toml" --obs "$W/thermal/obs.csv" --out "$W/calib-thermal.json" \
    --model strict
put calibration_json "$W/calib.json" sim-calib.json
put calibration_json "$W/calib-thermal.json" drift-calib.json
cp "$W/calib.json" targets/data/calib.json
cp "$W/calib-thermal.json" targets/data/calib-thermal.json
head -6 "$W/attitude-corrections.csv" > "$W/att-5.csv"
put attitude_corrections "$W/att-5.csv" sim-5-images.csv

# Rendered images of a 64 x 48 detector, each format, and what extract makes of them.
cat > "$W/render.toml" <<'EOF'
seed = 7
images = 2
[camera.detector]
width = 64
height = 48
pixel_pitch_mm = 0.021
[render]
exposure_s = 0.5
psf = "gaussian"
psf_sigma_px = 1.0
EOF
for f in fits tiff png; do
    nav render "$W/render.toml" --out "$W/render-$f" --format "$f"
    put "$f" "$W/render-$f/$(ls "$W/render-$f" | grep -m1 "\.$f$")" "render-64x48.$f"
    [ "$f" = png ] && put png_crc "$S/png/render-64x48.png" render-64x48.png
done
put attitude_csv "$W/render-fits/attitude.csv" render-attitude.csv
# navcal writes no JPEG or BMP: their seeds (a 64 x 48 sky, grey and colour) come from an
# ignored test of the decoders that writes them with the image crate's encoders.
(cd .. && cargo test -p navcal-images --lib write_fuzz_seeds -- --ignored --quiet >/dev/null)
nav extract --camera "$W/render-fits/camera.toml" --out "$W/stars.csv" "$W/render-fits"/*.fits
put stars_csv "$W/stars.csv" render-stars.csv

# A lost-in-space database of a small region of the sky.
nav lis-db build --catalog synthetic:3:200000:7 --fov-deg 30..30 --mag-limit 4 --region 30,20,20 --out "$W/db.lis"
put lis_db "$W/db.lis" region-30deg.lis
put lis_db_sealed "$W/db.lis" region-30deg.lis
ls -la "$S"/* >&2

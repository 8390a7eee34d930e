//! `navcal bench extract`: star-extraction throughput and accuracy on seeded rendered frames
//! (docs/benchmarks.md "Star extraction"), side by side with SEP and photutils'
//! `DAOStarFinder` run on the same frames in a Python subprocess (the script,
//! `extract_peers.py`, is embedded and written next to the frames). Every tool's
//! detections are scored here against the rendered truth the same way: completeness at
//! SNR ≥ 10, false detections, centroid RMS.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;
use rand::Rng;
use rayon::prelude::*;

use crate::bench::harness::{load_average, process_cpu_s, thread_cpu_s};
use navcal_images::extract::detect::{self, DetectSettings};
use navcal_images::extract::{extract, Background, Centroider, ExtractOptions};
use navcal_images::formats::{write_image, Format, SampleType, WriteOptions};
use navcal_images::Image;
use navcal_sim::render::{photometry, render_image, Psf, Sensor, Spot};
use navcal_sim::render_section::RenderSection;
use navcal_sim::simulate::rng_for;

/// The peer script, written to the frame directory at run time.
const PEER_SCRIPT: &str = include_str!("extract_peers.py");
/// How the peers' environment is made (printed when it is missing).
const PEER_INSTALL: &str = "python3 -m venv target/peer-venv && \
     target/peer-venv/bin/pip install sep photutils astropy numpy";

/// RNG streams of the bench's frames (the simulation uses 1–3, the renderer 16–18).
const STREAM_STARS: u64 = 40;
const STREAM_NOISE: u64 = 41;
const STREAM_COSMIC: u64 = 42;
const STREAM_HOT: u64 = 43;

/// Sky + dark electrons per pixel of the frames.
const SKY_E: f64 = 200.0;
/// A true star counts as found when a detection lies within this distance, px…
const FOUND_PX: f64 = 1.5;
/// …and a detection is false when no rendered star lies within this one.
const FALSE_PX: f64 = 3.0;

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal bench extract --images 2 --reps 1          # navcal alone, a few seconds
The documented run adds the peers, SEP and photutils' DAOStarFinder, on the same frames:
`--images 8 --peer sep,photutils` (they need the venv made by
`python3 -m venv target/peer-venv && target/peer-venv/bin/pip install sep photutils astropy numpy`;
--peer checks it first). The frames: N seeded renderings of SIZE x SIZE 16-bit pixels with
STARS stars each on a jittered grid (16 px apart at least), SNR log-uniform in [5, 300], PSF
sigma --psf-sigma-px, sky 200 e-/px, read noise 10 e-, gain 0.5 ADU/e-, hot pixels (2e-5 of
the pixels) and 4 cosmic rays a frame. Times are the best of --reps repetitions over the
batch; rates are per CPU second of the measuring thread (navcal) or process (peers), so
other load does not inflate them much; the wall-clock thread scaling is printed with the
load average.")]
pub struct ExtractBenchArgs {
    /// Frames to render and extract.
    #[arg(long, default_value_t = 8)]
    pub images: usize,
    /// Frame width and height, px.
    #[arg(long, default_value_t = 1024)]
    pub size: usize,
    /// Stars per frame.
    #[arg(long, default_value_t = 196)]
    pub stars: usize,
    /// Seed of the frames.
    #[arg(long, default_value_t = 12)]
    pub seed: u64,
    /// PSF σ of the frames and of every tool's filter, px.
    #[arg(long, default_value_t = 1.2)]
    pub psf_sigma_px: f64,
    /// Detection threshold, σ of the (filtered) noise, for navcal and the peers.
    #[arg(long, default_value_t = 5.0)]
    pub threshold_sigma: f64,
    /// Thread count compared with one thread (threads scale over images).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Repetitions of each timing (the best is kept).
    #[arg(long, default_value_t = 3)]
    pub reps: usize,
    /// Peers to run on the same frames: sep, photutils, or both joined by a comma.
    #[arg(long, value_delimiter = ',', value_name = "TOOLS")]
    pub peer: Vec<String>,
    /// Python interpreter of the peers.
    #[arg(long, default_value = "target/peer-venv/bin/python")]
    pub python: PathBuf,
    /// Keep the frames (FITS), stars_truth.csv and the peer script in DIR (default: a
    /// temporary directory, removed).
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
}

/// One rendered star.
#[derive(Clone, Copy, Debug)]
struct TrueStar {
    s: f64,
    l: f64,
    electrons: f64,
    snr: f64,
}

/// Electrons giving `snr` by the CCD equation `F/√(F + A·(b + σ_r²))`, A = 4πσ².
fn electrons_for_snr(snr: f64, psf_sigma: f64, background_e: f64, read_e: f64) -> f64 {
    let b = 4.0 * std::f64::consts::PI * psf_sigma * psf_sigma * (background_e + read_e * read_e);
    let s2 = snr * snr;
    0.5 * (s2 + (s2 * s2 + 4.0 * s2 * b).sqrt())
}

fn render_section(psf_sigma: f64) -> RenderSection {
    RenderSection {
        psf_sigma_px: psf_sigma,
        hot_pixel_fraction: 2e-5,
        cosmic_rays_per_image: 4.0,
        ..RenderSection::default()
    }
}

/// The seeded frames and their truth.
fn render_frames(a: &ExtractBenchArgs) -> (Vec<Image>, Vec<Vec<TrueStar>>) {
    let (w, h) = (a.size, a.size);
    let r = render_section(a.psf_sigma_px);
    let sensor = Sensor::new(&r, w, h, SKY_E, &mut rng_for(a.seed, STREAM_HOT, 0));
    let psf = Psf::from_section(&r);
    let cells = (a.stars as f64).sqrt().ceil().max(1.0) as usize;
    let cell = w.min(h) as f64 / cells as f64;
    let margin = 8.0f64.min(cell / 2.0 - 0.5);
    let mut images = Vec::with_capacity(a.images);
    let mut truths = Vec::with_capacity(a.images);
    for k in 0..a.images as u64 {
        let mut rng = rng_for(a.seed, STREAM_STARS, k);
        let mut truth = Vec::with_capacity(a.stars);
        for i in 0..a.stars {
            let (cx, cy) = ((i % cells) as f64 * cell, (i / cells) as f64 * cell);
            let s = cx + margin + rng.gen::<f64>() * (cell - 2.0 * margin);
            let l = cy + margin + rng.gen::<f64>() * (cell - 2.0 * margin);
            let snr = 5.0 * (60.0f64).powf(rng.gen::<f64>());
            let electrons =
                electrons_for_snr(snr, a.psf_sigma_px, sensor.background_e(), r.read_noise_e);
            let snr =
                photometry::expected_snr(&r, electrons, psf.variance(), sensor.background_e());
            truth.push(TrueStar {
                s,
                l,
                electrons,
                snr,
            });
        }
        let spots: Vec<Spot> = truth
            .iter()
            .map(|t| Spot {
                path: vec![(t.s, t.l)],
                electrons: t.electrons,
            })
            .collect();
        let cosmic = sensor.cosmic_rays(&mut rng_for(a.seed, STREAM_COSMIC, k));
        let (img, _) = render_image(
            w,
            h,
            &psf,
            &sensor,
            &spots,
            &cosmic,
            &mut rng_for(a.seed, STREAM_NOISE, k),
        );
        images.push(img);
        truths.push(truth);
    }
    (images, truths)
}

/// What one tool's detections scored against the truth.
#[derive(Clone, Copy, Debug, Default)]
struct Score {
    /// Stars at SNR ≥ 10 and how many were found.
    bright: usize,
    found: usize,
    false_detections: usize,
    /// Centroid RMS per axis, px, of the found stars with SNR in [10, 30), [30, 100) and
    /// ≥ 100 (per band, so a tool that misses faint stars is not flattered).
    rms: [f64; 3],
}

/// The SNR bands of the centroid RMS.
const BANDS: [f64; 3] = [10.0, 30.0, 100.0];

fn score(truths: &[Vec<TrueStar>], found: &[Vec<(f64, f64)>]) -> Score {
    let mut sc = Score::default();
    let (mut ss, mut nn) = ([0.0f64; 3], [0usize; 3]);
    for (truth, dets) in truths.iter().zip(found) {
        let d2 = |t: &TrueStar, d: &(f64, f64)| (d.0 - t.s).powi(2) + (d.1 - t.l).powi(2);
        for t in truth.iter().filter(|t| t.snr >= BANDS[0]) {
            sc.bright += 1;
            let best = dets.iter().map(|d| d2(t, d)).fold(f64::INFINITY, f64::min);
            if best <= FOUND_PX * FOUND_PX {
                sc.found += 1;
                let band = BANDS.iter().rposition(|&b| t.snr >= b).unwrap_or(0);
                ss[band] += best;
                nn[band] += 1;
            }
        }
        sc.false_detections += dets
            .iter()
            .filter(|d| truth.iter().all(|t| d2(t, d) > FALSE_PX * FALSE_PX))
            .count();
    }
    for b in 0..3 {
        sc.rms[b] = (ss[b] / (2.0 * nn[b].max(1) as f64)).sqrt();
    }
    sc
}

/// One row of the comparison.
struct Row {
    tool: String,
    detect_cpu_s: f64,
    full_cpu_s: f64,
    full_wall_s: f64,
    score: Score,
}

/// Best of `reps` runs of `f` over the batch: (thread CPU s, wall s).
fn best_of(reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    let (mut cpu, mut wall) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..reps.max(1) {
        let (c0, w0) = (thread_cpu_s(), Instant::now());
        f();
        cpu = cpu.min(thread_cpu_s() - c0);
        wall = wall.min(w0.elapsed().as_secs_f64());
    }
    (cpu, wall)
}

fn positions(images: &[Image], opts: &ExtractOptions) -> Result<Vec<Vec<(f64, f64)>>> {
    images
        .iter()
        .map(|img| {
            Ok(extract(img, opts)?
                .stars
                .iter()
                .map(|s| (s.s, s.l))
                .collect())
        })
        .collect()
}

/// Fail at once, before rendering, when a peer cannot run.
fn check_peers(python: &Path, peers: &[String]) -> Result<()> {
    let mut modules = vec!["numpy", "astropy"];
    for p in peers {
        match p.as_str() {
            "sep" => modules.push("sep"),
            "photutils" => modules.push("photutils"),
            other => bail!("--peer {other:?}: the peers are sep and photutils"),
        }
    }
    let ok = Command::new(python)
        .args(["-c", &format!("import {}", modules.join(", "))])
        .output();
    let why = match ok {
        Ok(o) if o.status.success() => return Ok(()),
        Ok(o) => String::from_utf8_lossy(&o.stderr)
            .trim()
            .lines()
            .last()
            .unwrap_or("")
            .to_string(),
        Err(e) => e.to_string(),
    };
    bail!(
        "--peer {} needs a Python with {}, and {} cannot import them ({why}); make the peers' \
         environment with `{PEER_INSTALL}` (or choose an interpreter with --python)",
        peers.join(","),
        modules.join(", "),
        python.display()
    )
}

/// Runs one peer on the frames in `dir`: its row and its settings line.
fn run_peer(
    a: &ExtractBenchArgs,
    tool: &str,
    dir: &Path,
    truths: &[Vec<TrueStar>],
) -> Result<(Row, String)> {
    let script = dir.join("extract_peers.py");
    let out = Command::new(&a.python)
        .arg(&script)
        .args(["--tool", tool, "--frames"])
        .arg(dir)
        .args(["--sigma-px", &a.psf_sigma_px.to_string()])
        .args(["--threshold", &a.threshold_sigma.to_string()])
        .args(["--reps", &a.reps.to_string()])
        .output()
        .with_context(|| format!("running {} {}", a.python.display(), script.display()))?;
    if !out.status.success() {
        bail!(
            "peer {tool} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout)
        .with_context(|| format!("reading peer {tool}'s JSON output"))?;
    let num = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let frames = v["positions"]
        .as_array()
        .ok_or_else(|| anyhow!("peer {tool}: no positions in its output"))?;
    if frames.len() != truths.len() {
        bail!(
            "peer {tool} returned {} frames, {} were rendered",
            frames.len(),
            truths.len()
        );
    }
    let found: Vec<Vec<(f64, f64)>> = frames
        .iter()
        .map(|f| {
            f.as_array()
                .map(|ps| {
                    ps.iter()
                        .filter_map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
                        .collect()
                })
                .unwrap_or_default()
        })
        .collect();
    let row = Row {
        tool: tool.to_string(),
        detect_cpu_s: num("detect_cpu_s"),
        full_cpu_s: num("full_cpu_s"),
        full_wall_s: num("full_wall_s"),
        score: score(truths, &found),
    };
    Ok((row, v["settings"].as_str().unwrap_or("").to_string()))
}

fn load_note() -> String {
    load_average()
        .map(|l| format!("load average {l:.2}"))
        .unwrap_or_default()
}

pub fn bench_extract(a: ExtractBenchArgs) -> Result<()> {
    if a.images == 0 || a.stars == 0 || a.size < 64 {
        bail!("--images and --stars must be at least 1 and --size at least 64");
    }
    if a.threads < 2 {
        bail!("--threads must be at least 2 (it is compared with one thread)");
    }
    if !a.peer.is_empty() {
        check_peers(&a.python, &a.peer)?;
    }
    let tmp;
    let dir: PathBuf = match &a.dir {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            d.clone()
        }
        None => {
            tmp = tempfile::tempdir().context("creating a temporary directory")?;
            tmp.path().to_path_buf()
        }
    };
    let (images, truths) = render_frames(&a);
    if !a.peer.is_empty() || a.dir.is_some() {
        write_frames(&dir, &images, &truths)?;
    }
    let psf_opts = ExtractOptions {
        psf_sigma_px: a.psf_sigma_px,
        threshold_sigma: a.threshold_sigma,
        ..ExtractOptions::default()
    };
    psf_opts.validate()?;
    let mut rows = navcal_rows(&a, &images, &truths, &psf_opts)?;
    let scaling = thread_scaling(&a, &images, &psf_opts)?;
    let mut peer_settings = Vec::new();
    for tool in &a.peer {
        let (row, s) = run_peer(&a, tool, &dir, &truths)?;
        rows.push(row);
        peer_settings.push(s);
    }
    print_tables(&a, &rows, &scaling);
    print_settings(&a, &peer_settings);
    Ok(())
}

/// The frames as FITS, their truth and the peers' script, for the peers (and `--dir`).
fn write_frames(dir: &Path, images: &[Image], truths: &[Vec<TrueStar>]) -> Result<()> {
    let opts = WriteOptions::new(SampleType::U16);
    for (k, img) in images.iter().enumerate() {
        let p = dir.join(format!("frame_{k:04}.fits"));
        write_image(&p, img, Format::Fits, &opts)?;
    }
    let mut csv = String::from("image,s,l,electrons,snr\n");
    for (k, t) in truths.iter().enumerate() {
        for s in t {
            csv += &format!("{k},{},{},{},{}\n", s.s, s.l, s.electrons, s.snr);
        }
    }
    std::fs::write(dir.join("stars_truth.csv"), csv)?;
    std::fs::write(dir.join("extract_peers.py"), PEER_SCRIPT)?;
    Ok(())
}

/// navcal's rows: the detection path alone, then the full extraction with the PSF fit and
/// with the weighted centroid, each scored against the truth.
fn navcal_rows(
    a: &ExtractBenchArgs,
    images: &[Image],
    truths: &[Vec<TrueStar>],
    psf_opts: &ExtractOptions,
) -> Result<Vec<Row>> {
    let weighted_opts = ExtractOptions {
        centroider: Centroider::Weighted,
        ..psf_opts.clone()
    };
    let settings = DetectSettings {
        threshold_sigma: psf_opts.threshold_sigma,
        min_area: psf_opts.min_area,
        psf_sigma_px: psf_opts.psf_sigma_px,
        deblend_sigma: psf_opts.deblend_sigma,
    };
    let (detect_cpu, _) = best_of(a.reps, || {
        for img in images {
            let bg = Background::estimate(img, psf_opts.tile);
            black_box(detect::run(img, &bg, &settings));
        }
    });
    let mut rows = Vec::new();
    for (name, opts) in [
        ("navcal (PSF fit)", psf_opts),
        ("navcal (weighted centroid)", &weighted_opts),
    ] {
        let mut err = None;
        let (cpu, wall) = best_of(a.reps, || {
            for img in images {
                if let Err(e) = extract(img, opts).map(black_box) {
                    err = Some(e);
                }
            }
        });
        if let Some(e) = err {
            return Err(e.into());
        }
        rows.push(Row {
            tool: name.to_string(),
            detect_cpu_s: detect_cpu,
            full_cpu_s: cpu,
            full_wall_s: wall,
            score: score(truths, &positions(images, opts)?),
        });
    }
    Ok(rows)
}

/// Threads scale over images: the same batch on 1 and N threads, `(threads, wall, CPU)`.
fn thread_scaling(
    a: &ExtractBenchArgs,
    images: &[Image],
    psf_opts: &ExtractOptions,
) -> Result<Vec<(usize, f64, f64)>> {
    let mut scaling = Vec::new();
    for t in [1, a.threads] {
        let pool = navcal_estimator::thread_pool(t)?;
        let (mut wall, mut cpu) = (f64::INFINITY, f64::INFINITY);
        for _ in 0..a.reps.max(1) {
            let (c0, w0) = (process_cpu_s(), Instant::now());
            pool.install(|| {
                images.par_iter().for_each(|img| {
                    black_box(extract(img, psf_opts).ok());
                })
            });
            wall = wall.min(w0.elapsed().as_secs_f64());
            cpu = cpu.min(process_cpu_s() - c0);
        }
        scaling.push((t, wall, cpu));
    }
    Ok(scaling)
}

/// The one-thread table (every tool), the ratios to SEP and the threads table.
fn print_tables(a: &ExtractBenchArgs, rows: &[Row], scaling: &[(usize, f64, f64)]) {
    let px = (a.size * a.size * a.images) as f64;
    let n = a.images as f64;
    println!(
        "# navcal bench extract ({} frames of {} x {} px, {} stars a frame, seed {}, PSF σ {} px, \
         threshold {}σ, {} cores, {})",
        a.images,
        a.size,
        a.size,
        a.stars,
        a.seed,
        a.psf_sigma_px,
        a.threshold_sigma,
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        load_note()
    );
    println!(
        "\n### Star extraction, one thread (best of {} runs; CPU time per frame)\n",
        a.reps
    );
    println!(
        "| tool | detection path, Mpx/s CPU | detection, ms CPU/frame | full extraction, Mpx/s CPU \
         | full, ms CPU/frame | full, Mpx/s wall | completeness SNR ≥ 10 | false detections | \
         centroid RMS px/axis, SNR 10–30 | SNR 30–100 | SNR ≥ 100 |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let sc = r.score;
        println!(
            "| {} | {:.1} | {:.2} | {:.1} | {:.2} | {:.1} | {:.2} % ({}/{}) | {} in {} frames | {:.4} | {:.4} | {:.4} |",
            r.tool,
            px / r.detect_cpu_s / 1e6,
            r.detect_cpu_s / n * 1e3,
            px / r.full_cpu_s / 1e6,
            r.full_cpu_s / n * 1e3,
            px / r.full_wall_s / 1e6,
            100.0 * sc.found as f64 / sc.bright.max(1) as f64,
            sc.found,
            sc.bright,
            sc.false_detections,
            a.images,
            sc.rms[0],
            sc.rms[1],
            sc.rms[2]
        );
    }
    if let Some(sep) = rows.iter().find(|r| r.tool == "sep") {
        println!();
        for r in rows.iter().filter(|r| r.tool.starts_with("navcal")) {
            println!(
                "- {} / sep throughput (CPU): detection path {:.2}x, full extraction {:.2}x",
                r.tool,
                sep.detect_cpu_s / r.detect_cpu_s,
                sep.full_cpu_s / r.full_cpu_s
            );
        }
    }
    println!(
        "\n### navcal, threads over images (PSF fit, wall clock, {})\n",
        load_note()
    );
    println!("| threads | Mpx/s wall | ms wall/frame | ms CPU/frame (getrusage) | speed-up |");
    println!("|---|---|---|---|---|");
    let one = scaling[0].1;
    for (t, wall, cpu) in scaling {
        println!(
            "| {t} | {:.1} | {:.2} | {:.2} | {:.2}x |",
            px / wall / 1e6,
            wall / n * 1e3,
            cpu / n * 1e3,
            one / wall
        );
    }
}

/// What each tool was run with.
fn print_settings(a: &ExtractBenchArgs, peer_settings: &[String]) {
    println!("\nSettings:\n");
    println!(
        "- navcal: extract defaults (background tile 64, threshold {}σ of the filtered noise, \
         min area 5, matched Gaussian filter σ {} px, defect cleaning); detection path = \
         background + subtraction + defect cleaning + filter + threshold + labelling + \
         deblending, up to the candidate list; full = with the centroids",
        a.threshold_sigma, a.psf_sigma_px
    );
    for s in peer_settings {
        println!("- {s}");
    }
    if !a.peer.is_empty() {
        println!(
            "- peers: timed inside Python around the extraction calls only (process CPU time, \
             best of {} runs), frames read beforehand; OMP/BLAS threads 1",
            a.reps
        );
    }
}

//! Performance measurements behind `navcal bench`: in-memory fold throughput of
//! the calibration linearizations (docs/spec.md §4, §5), thread scaling of the per-thread
//! accumulators merged in order (docs/spec.md §5), and CPU-time / peak-memory probes (getrusage)
//! for the end-to-end runs the command line makes in child processes. The rows come from
//! `navcal_sim::generator::Synthetic`.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use navcal_estimator::{
    fold_slice, thread_pool, EstimationError, Linearization, NormalEquations,
    ParallelSliceLinearization, SharedBlockNormals, SliceSource, StreamingLinearization,
};
use navcal_models::camera::fit_polynomial;
use navcal_models::frames::Detector;
use navcal_models::problems::{CalibrationLinearization, CalibrationProblem, N_EXTERNAL};
use navcal_models::{CameraModel, Observation};

use navcal_io::FileError;
use navcal_sim::generator::Synthetic;

// ---------------------------------------------------------------------------------------
// Clocks and resource usage.

/// CPU time of the calling thread, s (immune to other processes' load).
pub fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// User + system CPU time of this process (all threads), s.
pub fn process_cpu_s() -> f64 {
    let u = rusage(libc::RUSAGE_SELF);
    tv(u.ru_utime) + tv(u.ru_stime)
}

fn rusage(who: libc::c_int) -> libc::rusage {
    // SAFETY: an all-zero rusage is a valid value; getrusage fills it.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointer to a rusage.
    unsafe { libc::getrusage(who, &mut u) };
    u
}

fn tv(t: libc::timeval) -> f64 {
    t.tv_sec as f64 + t.tv_usec as f64 * 1e-6
}

/// The 1-minute load average (how busy the machine was while measuring).
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// What one child process cost.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChildUsage {
    pub wall_s: f64,
    pub cpu_s: f64,
    /// Peak resident set, bytes.
    pub max_rss_bytes: u64,
}

/// Runs `program args…` to completion and measures it (wall clock, CPU time, peak RSS of
/// that child alone, from wait4). A failed child is an error carrying its stderr.
///
/// Linux carries the parent's peak RSS into a child's `ru_maxrss` across fork and exec, so
/// a large measuring process must start the child through a small one (`navcal bench
/// --measure-child`), which reports with [`ChildUsage::to_line`].
pub fn run_child(program: &Path, args: &[&std::ffi::OsStr]) -> Result<ChildUsage, String> {
    run_child_capturing(program, args).map(|(u, _)| u)
}

impl ChildUsage {
    /// `wall_s cpu_s max_rss_bytes` on one line.
    pub fn to_line(self) -> String {
        format!("{} {} {}", self.wall_s, self.cpu_s, self.max_rss_bytes)
    }

    /// The inverse of [`ChildUsage::to_line`] (the last line of `text` that parses).
    pub fn from_text(text: &str) -> Option<Self> {
        text.lines().rev().find_map(|l| {
            let mut it = l.split_whitespace();
            let u = ChildUsage {
                wall_s: it.next()?.parse().ok()?,
                cpu_s: it.next()?.parse().ok()?,
                max_rss_bytes: it.next()?.parse().ok()?,
            };
            it.next().is_none().then_some(u)
        })
    }
}

/// [`run_child`], also returning what the child printed on stdout.
pub fn run_child_capturing(
    program: &Path,
    args: &[&std::ffi::OsStr],
) -> Result<(ChildUsage, String), String> {
    let out_file = tempfile::tempfile().map_err(|e| format!("cannot create a temp file: {e}"))?;
    let out_read = out_file
        .try_clone()
        .map_err(|e| format!("cannot create a temp file: {e}"))?;
    let err_file = tempfile::tempfile().map_err(|e| format!("cannot create a temp file: {e}"))?;
    let err_read = err_file
        .try_clone()
        .map_err(|e| format!("cannot create a temp file: {e}"))?;
    let start = Instant::now();
    let child = Command::new(program)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::from(out_file))
        .stderr(Stdio::from(err_file))
        .spawn()
        .map_err(|e| format!("cannot run {}: {e}", program.display()))?;
    let pid = child.id() as libc::pid_t;
    let mut status: libc::c_int = 0;
    // SAFETY: an all-zero rusage is valid; wait4 fills it for the child it reaps.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: pid is our own unreaped child; the pointers are valid.
    let rc = unsafe { libc::wait4(pid, &mut status, 0, &mut u) };
    let wall_s = start.elapsed().as_secs_f64();
    drop(child);
    if rc != pid {
        return Err(format!("waiting for {} failed", program.display()));
    }
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        use std::io::{Read, Seek};
        let mut f = err_read;
        let mut text = String::new();
        let _ = f.rewind().and_then(|_| f.read_to_string(&mut text));
        return Err(format!(
            "{} {:?} failed: {}",
            program.display(),
            args,
            text.trim()
        ));
    }
    let mut stdout = String::new();
    {
        use std::io::{Read, Seek};
        let mut f = out_read;
        let _ = f.rewind().and_then(|_| f.read_to_string(&mut stdout));
    }
    Ok((
        ChildUsage {
            wall_s,
            cpu_s: tv(u.ru_utime) + tv(u.ru_stime),
            // Linux reports ru_maxrss in KiB.
            max_rss_bytes: u.ru_maxrss.max(0) as u64 * 1024,
        },
        stdout,
    ))
}

// ---------------------------------------------------------------------------------------
// In-memory folds.

/// The polynomial the paper's stepwise solve estimates, fitted to the ground camera.
fn start_polynomial(synth: &Synthetic) -> Box<dyn CameraModel> {
    let ground = synth.ground_camera();
    Box::new(
        fit_polynomial(ground.internal.as_ref(), 3, 8).expect("cubic fit of the ground camera"),
    )
}

/// One fold measured: observations per second of CPU time, best of the repetitions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FoldRate {
    pub observations: u64,
    /// Best CPU seconds per pass.
    pub cpu_s: f64,
    /// Wall seconds per pass of the same repetition.
    pub wall_s: f64,
}

impl FoldRate {
    pub fn per_s(&self) -> f64 {
        self.observations as f64 / self.cpu_s
    }

    pub fn per_wall_s(&self) -> f64 {
        self.observations as f64 / self.wall_s
    }
}

fn best_of(
    reps: usize,
    observations: u64,
    cpu: fn() -> f64,
    by_wall: bool,
    f: &mut dyn FnMut(usize) -> Result<(), EstimationError>,
) -> Result<FoldRate, EstimationError> {
    let mut best = FoldRate {
        observations,
        cpu_s: f64::INFINITY,
        wall_s: f64::INFINITY,
    };
    for rep in 0..reps.max(1) {
        let (c0, t0) = (cpu(), Instant::now());
        f(rep)?;
        let (c, w) = (cpu() - c0, t0.elapsed().as_secs_f64());
        // Fold rates (one thread) keep the repetition with the least CPU time, which other
        // load does not inflate; the wall-clock thread comparison keeps the fastest wall.
        let better = if by_wall {
            w < best.wall_s
        } else {
            c < best.cpu_s
        };
        if better {
            best.cpu_s = c.max(1e-9);
            best.wall_s = w.max(1e-9);
        }
    }
    Ok(best)
}

/// Fold throughputs on one thread, CPU time of the thread.
#[derive(Clone, Debug)]
pub struct FoldRates {
    /// The shared-block accumulator alone on prepared monomials (internal step kernel).
    pub internal_kernel: FoldRate,
    /// A full internal-step pass: star through the mounting, monomials, accumulate.
    pub internal: FoldRate,
    /// A Gauss-Newton pass of the external step (3 angles free): residuals, Jacobians, fold.
    pub external: FoldRate,
    /// A pass of the joint solve (3 angles + 20 coefficients).
    pub joint: FoldRate,
}

/// Measures the in-memory folds over `obs`.
pub fn fold_rates(
    synth: &Synthetic,
    obs: &[Observation],
    reps: usize,
) -> Result<FoldRates, EstimationError> {
    let camera = start_polynomial(synth);
    let problem = CalibrationProblem::new(camera.as_ref(), 1.0);
    let x0 = CalibrationProblem::start(&synth.ground_camera().mounting, camera.as_ref());
    let np = x0.len();
    let n = obs.len() as u64;
    let internal_free: Vec<usize> = (N_EXTERNAL..np).collect();
    let external_free: Vec<usize> = (0..N_EXTERNAL).collect();
    let joint_free: Vec<usize> = (0..np).collect();
    // Prepared monomials and residuals: what the kernel sees after the per-star work.
    let poly: &navcal_models::camera::PointingPolynomial =
        camera.as_any().downcast_ref().expect("a polynomial");
    let nt = poly.n_terms();
    let mut design = vec![0.0; obs.len() * nt];
    for (o, d) in obs.iter().zip(design.chunks_exact_mut(nt)) {
        poly.monomials(o.s, o.l, d);
    }
    let internal_kernel = best_of(reps, n, thread_cpu_s, false, &mut |_| {
        let mut acc = SharedBlockNormals::new(nt, 2);
        for (k, d) in design.chunks_exact(nt).enumerate() {
            let r = [1e-6 * (k & 7) as f64, -1e-6];
            acc.add(d, &r, 1.0);
        }
        std::hint::black_box(acc.rtr());
        Ok(())
    })?;
    let internal = best_of(reps, n, thread_cpu_s, false, &mut |rep| {
        // New angles every repetition, so the specialised path really makes its pass.
        let mut x = x0.clone();
        x[0] += 1e-9 * rep as f64;
        let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(obs));
        std::hint::black_box(lin.normals(&x, &internal_free)?);
        Ok(())
    })?;
    let general = |free: &[usize]| {
        best_of(reps, n, thread_cpu_s, false, &mut |_| {
            let mut lin = StreamingLinearization::new(&problem, SliceSource::new(obs));
            std::hint::black_box(lin.normals(&x0, free)?);
            Ok(())
        })
    };
    // The external step as `calibrate` runs it: the external fold of CalibrationLinearization.
    let external = best_of(reps, n, thread_cpu_s, false, &mut |_| {
        let mut lin = CalibrationLinearization::new(&problem, SliceSource::new(obs));
        std::hint::black_box(lin.normals(&x0, &external_free)?);
        Ok(())
    })?;
    Ok(FoldRates {
        internal_kernel,
        internal,
        external,
        joint: general(&joint_free)?,
    })
}

/// Wall time of one pass on 1 and on `threads` threads (per-thread accumulators merged in
/// order), for the internal, external and joint folds.
#[derive(Clone, Debug)]
pub struct ThreadScaling {
    /// (fold name, one thread, `threads` threads)
    pub folds: Vec<(&'static str, FoldRate, FoldRate)>,
}

/// Measures thread scaling over `obs`: process CPU and wall time per pass.
pub fn thread_scaling(
    synth: &Synthetic,
    obs: &[Observation],
    threads: usize,
    reps: usize,
) -> Result<ThreadScaling, EstimationError> {
    let camera = start_polynomial(synth);
    let problem = CalibrationProblem::new(camera.as_ref(), 1.0);
    let x0 = CalibrationProblem::start(&synth.ground_camera().mounting, camera.as_ref());
    let np = x0.len();
    let n = obs.len() as u64;
    let internal_free: Vec<usize> = (N_EXTERNAL..np).collect();
    let sets: [(&'static str, Vec<usize>); 3] = [
        ("internal", internal_free.clone()),
        ("external", (0..N_EXTERNAL).collect()),
        ("joint", (0..np).collect()),
    ];
    let mut folds = Vec::new();
    for (name, free) in &sets {
        let mut rates = Vec::new();
        for t in [1, threads] {
            let pool = thread_pool(t)?;
            let rate = if *name != "joint" {
                best_of(reps, n, process_cpu_s, true, &mut |rep| {
                    let mut x = x0.clone();
                    x[0] += 1e-9 * rep as f64;
                    let fold = |part: &[Observation], _first: u64| {
                        CalibrationLinearization::new(&problem, SliceSource::new(part))
                            .normals(&x, free)
                    };
                    let merged: Option<NormalEquations> =
                        fold_slice(&pool, obs, 4 * t, None, 0, fold)?;
                    std::hint::black_box(merged);
                    Ok(())
                })?
            } else {
                let mut lin = ParallelSliceLinearization::new(&problem, obs, t)?;
                best_of(reps, n, process_cpu_s, true, &mut |_| {
                    std::hint::black_box(lin.normals(&x0, free)?);
                    Ok(())
                })?
            };
            rates.push(rate);
        }
        folds.push((*name, rates[0], rates[1]));
    }
    Ok(ThreadScaling { folds })
}

/// CSV parse throughput: one streaming pass (parse, validate, star directions) of `path`,
/// CPU time of this thread; returns (bytes/s, rows/s).
pub fn csv_parse_rate(path: &Path, detector: Detector) -> Result<(f64, f64), FileError> {
    let mut file = navcal_io::observations::csv::ObservationFile::open(path, detector)?;
    let c0 = thread_cpu_s();
    let stats = file.scan()?;
    let c = (thread_cpu_s() - c0).max(1e-9);
    Ok((stats.bytes as f64 / c, stats.rows as f64 / c))
}

/// A scratch directory with a generated data set: obs.csv and camera.toml.
pub struct DataSet {
    pub dir: PathBuf,
    pub csv: PathBuf,
    pub camera: PathBuf,
    pub rows: u64,
    pub bytes: u64,
}

impl DataSet {
    /// Writes `rows` rows of `synth` and its ground camera into `dir`.
    pub fn write(synth: &Synthetic, dir: &Path, rows: u64) -> Result<Self, FileError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| FileError::new(dir, navcal_io::FileErrorKind::Write(e)))?;
        let csv = dir.join("obs.csv");
        let camera = dir.join("camera.toml");
        let bytes = synth.write_csv(&csv, rows)?;
        synth.ground_camera().write(&camera)?;
        Ok(Self {
            dir: dir.to_path_buf(),
            csv,
            camera,
            rows,
            bytes,
        })
    }
}

/// The paper's stepwise calibration of observations already in memory (one thread), as
/// the peer's "solve alone" is timed: returns (CPU s of the thread, wall s).
pub fn solve_in_memory(
    synth: &Synthetic,
    obs: &[Observation],
) -> Result<(f64, f64), navcal_pipeline::PipelineError> {
    let cfg = navcal_pipeline::CalibrateConfig::paper();
    let ground = synth.ground_camera();
    let start = navcal_pipeline::starting_camera(ground.internal.as_ref(), cfg.model)?;
    let (c0, t0) = (thread_cpu_s(), Instant::now());
    let run = navcal_pipeline::calibrate(
        &ground.mounting,
        start.as_ref(),
        SliceSource::with_chunk(obs, navcal_io::observations::csv::DEFAULT_CHUNK_ROWS),
        &cfg,
    )?;
    std::hint::black_box(run);
    Ok((thread_cpu_s() - c0, t0.elapsed().as_secs_f64()))
}

//! `navcal bench`: the measurements (recorded in docs/benchmarks.md) on data it
//! generates (seeded), printed as markdown tables `| measure | value | unit | note |`; and
//! `--generate DIR` to write a seeded data set (obs.csv, camera.toml) for outside tools such
//! as docs/bench/peer.py. The measurement code lives in `crate::bench::harness`.

mod extract;
mod harness;
pub mod lis;

use std::ffi::OsStr;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use clap::Args;

use crate::bench::harness::{
    csv_parse_rate, fold_rates, load_average, run_child, run_child_capturing, solve_in_memory,
    thread_scaling, ChildUsage, DataSet, FoldRate,
};
use navcal_io::calib_file::Calibration;
use navcal_sim::generator::Synthetic;

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  navcal bench --quick                      # smoke run, a few seconds
  navcal bench                              # the documented run (10^6 rows, memory up to 10^6)
  navcal bench --max-rows 10000000          # memory up to 10^7 rows (writes a ~1.6 GB CSV)
  navcal bench --generate data/ --rows 1000000   # obs.csv + camera.toml for docs/bench/peer.py
  navcal bench extract --images 2 --reps 1  # star extraction (see `navcal bench extract --help`)
Fold rates are per CPU second of the measuring thread, so other load on the machine does not
inflate them; wall-clock figures (threads, end to end) are only meaningful on an idle machine,
and the table prints the load average next to them.")]
pub struct BenchArgs {
    /// A measurement of its own instead of the calibration tables.
    #[command(subcommand)]
    pub mode: Option<BenchMode>,
    /// Small sizes and few repetitions: a smoke run in seconds.
    #[arg(long)]
    pub quick: bool,
    /// Write obs.csv and camera.toml of a seeded data set to DIR instead of measuring.
    #[arg(long, value_name = "DIR")]
    pub generate: Option<PathBuf>,
    /// Rows to generate with --generate.
    #[arg(long, default_value_t = 1_000_000)]
    pub rows: u64,
    /// Seed of the generated data.
    #[arg(long, default_value_t = 6)]
    pub seed: u64,
    /// Observations held in memory for the fold measurements (default 10^6; quick 2·10^4).
    #[arg(long)]
    pub fold_rows: Option<u64>,
    /// Rows of the end-to-end calibrate file (default 10^6; quick 2·10^4).
    #[arg(long)]
    pub e2e_rows: Option<u64>,
    /// Largest N of the peak-memory series 10^4, 10^5, … (default 10^6; quick 10^5).
    #[arg(long)]
    pub max_rows: Option<u64>,
    /// Thread count compared with one thread.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Directory for the generated files (default: a fresh temporary directory, removed).
    #[arg(long, value_name = "DIR")]
    pub dir: Option<PathBuf>,
    /// Also run the numpy/scipy peer (docs/bench/peer.py) on the end-to-end file and print
    /// the ratios (needs `pip install -r docs/bench/requirements.txt`).
    #[arg(long, value_name = "PEER.py")]
    pub peer: Option<PathBuf>,
    /// Python interpreter for --peer.
    #[arg(long, default_value = "python3")]
    pub python: String,
    /// Internal: run `navcal ARGS…` as a child of this small process and print its wall
    /// time, CPU time and peak RSS (how the peak-memory figures avoid counting the bench).
    #[arg(long, hide = true, num_args = 1.., allow_hyphen_values = true, value_name = "ARGS")]
    pub measure_child: Option<Vec<String>>,
}

#[derive(clap::Subcommand, Debug)]
pub enum BenchMode {
    /// Star extraction: throughput and accuracy on seeded rendered frames, side by side
    /// with SEP and photutils (docs/benchmarks.md "Star extraction").
    Extract(extract::ExtractBenchArgs),
    /// Lost-in-space solving side by side with cedar-solve on the same centroids
    /// (docs/benchmarks.md "Lost in space").
    Lis(lis::BenchLisOptions),
}

/// Prints the rows of one table.
struct Table {
    title: String,
}

impl Table {
    fn new(title: &str) -> Self {
        println!("\n### {title}\n");
        println!("| measure | value | unit | note |");
        println!("|---|---|---|---|");
        Self {
            title: title.to_string(),
        }
    }

    fn row(&self, measure: &str, value: f64, unit: &str, note: &str) {
        debug_assert!(!self.title.is_empty());
        println!("| {measure} | {} | {unit} | {note} |", fmt_value(value));
    }
}

fn fmt_value(v: f64) -> String {
    if v != 0.0 && (v.abs() >= 1e6 || v.abs() < 1e-3) {
        format!("{v:.4e}")
    } else {
        format!("{v:.4}")
    }
}

fn load_note() -> String {
    match load_average() {
        Some(l) => format!("load avg {l:.2}"),
        None => String::new(),
    }
}

pub fn bench_cmd(a: BenchArgs) -> Result<()> {
    match a.mode {
        Some(BenchMode::Extract(e)) => return extract::bench_extract(e),
        Some(BenchMode::Lis(o)) => return lis::bench_lis(&o, a.seed),
        None => {}
    }
    if let Some(args) = &a.measure_child {
        let exe = std::env::current_exe().context("locating the navcal executable")?;
        let args: Vec<&OsStr> = args.iter().map(OsStr::new).collect();
        let u = run_child(&exe, &args).map_err(|e| anyhow!(e))?;
        println!("{}", u.to_line());
        return Ok(());
    }
    let synth = Synthetic::paper(a.seed);
    if let Some(dir) = &a.generate {
        let set = DataSet::write(&synth, dir, a.rows)?;
        eprintln!(
            "navcal: wrote {} rows ({} bytes) to {} and the ground camera to {}",
            set.rows,
            set.bytes,
            set.csv.display(),
            set.camera.display()
        );
        return Ok(());
    }
    if a.threads < 2 {
        bail!("--threads must be at least 2 (it is compared with one thread)");
    }
    if let Some(peer) = &a.peer {
        check_peer(&a.python, peer)?;
    }
    let tmp;
    let root: PathBuf = match &a.dir {
        Some(d) => d.clone(),
        None => {
            tmp = tempfile::tempdir().context("creating a temporary directory")?;
            tmp.path().to_path_buf()
        }
    };
    let bench = Bench {
        sizes: Sizes::of(&a),
        exe: std::env::current_exe().context("locating the navcal executable")?,
        a: &a,
        synth,
        root,
    };
    bench.run()
}

/// How many observations each part of the scale bench uses.
struct Sizes {
    fold_rows: u64,
    e2e_rows: u64,
    max_rows: u64,
    reps: usize,
}

impl Sizes {
    fn of(a: &BenchArgs) -> Self {
        let (fold_rows, e2e_rows, max_rows, reps) = if a.quick {
            (20_000, 20_000, 100_000, 2)
        } else {
            (1_000_000, 1_000_000, 1_000_000, 5)
        };
        Self {
            fold_rows: a.fold_rows.unwrap_or(fold_rows).max(100),
            e2e_rows: a.e2e_rows.unwrap_or(e2e_rows).max(100),
            max_rows: a.max_rows.unwrap_or(max_rows).max(10_000),
            reps,
        }
    }
}

/// The scale bench (the tables of docs/benchmarks.md "`navcal bench`"): what every table
/// needs.
struct Bench<'a> {
    a: &'a BenchArgs,
    sizes: Sizes,
    synth: Synthetic,
    exe: PathBuf,
    root: PathBuf,
}

/// The end-to-end runs' calibrations and the first run's wall time (the peer's reference).
struct EndToEnd {
    outputs: Vec<PathBuf>,
    first_wall: f64,
}

impl Bench<'_> {
    fn run(&self) -> Result<()> {
        println!(
            "# navcal bench (seed {}, {} cores, {})",
            self.a.seed,
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1),
            load_note()
        );
        self.fold_tables()?;
        let set = DataSet::write(&self.synth, &self.root.join("e2e"), self.sizes.e2e_rows)?;
        let arrow = set.dir.join("obs.arrow");
        self.file_table(&set, &arrow)?;
        let e2e = self.end_to_end_table(&set, &arrow)?;
        std::fs::remove_file(&arrow).ok();
        if let Some(peer) = &self.a.peer {
            self.peer_table(peer, &set, &e2e)?;
        }
        self.memory_table(&set)
    }

    /// The in-memory fold kernels on one thread, then one pass on 1 against N threads.
    fn fold_tables(&self) -> Result<()> {
        let fold_rows = self.sizes.fold_rows;
        let obs = self.synth.observations(fold_rows);
        let rates = fold_rates(&self.synth, &obs, self.sizes.reps)?;
        let t = Table::new(&format!(
            "In-memory fold, one thread ({fold_rows} observations, CPU time of the thread)"
        ));
        let mobs = |r: &FoldRate| r.per_s() / 1e6;
        t.row(
            "internal step kernel (shared 10x10 block, prepared monomials)",
            mobs(&rates.internal_kernel),
            "M obs/s",
            "",
        );
        t.row(
            "internal step pass (star through mounting, monomials, block)",
            mobs(&rates.internal),
            "M obs/s",
            "",
        );
        t.row(
            "external step, one Gauss-Newton pass (3 free)",
            mobs(&rates.external),
            "M obs/s",
            "",
        );
        t.row(
            "joint, one pass (23 free)",
            mobs(&rates.joint),
            "M obs/s",
            "",
        );
        let threads = self.a.threads;
        let scaling = thread_scaling(&self.synth, &obs, threads, self.sizes.reps)?;
        let t = Table::new(&format!(
            "Threads: one pass, 1 vs {threads} threads ({fold_rows} observations, wall clock)"
        ));
        for (name, one, many) in &scaling.folds {
            t.row(
                &format!("{name}: 1 thread"),
                one.per_wall_s() / 1e6,
                "M obs/s",
                &load_note(),
            );
            t.row(
                &format!("{name}: {threads} threads"),
                many.per_wall_s() / 1e6,
                "M obs/s",
                "",
            );
            t.row(
                &format!("{name}: speed-up"),
                one.wall_s / many.wall_s,
                "x",
                "",
            );
        }
        Ok(())
    }

    /// The CSV's parse rate and its conversion to `arrow` (written here).
    fn file_table(&self, set: &DataSet, arrow: &Path) -> Result<()> {
        let (bytes_s, rows_s) = csv_parse_rate(&set.csv, self.synth.detector)?;
        let conv = run_child(
            &self.exe,
            &[
                OsStr::new("convert"),
                set.csv.as_os_str(),
                arrow.as_os_str(),
                OsStr::new("--camera"),
                set.camera.as_os_str(),
            ],
        )
        .map_err(|e| anyhow!(e))?;
        let t = Table::new(&format!(
            "Observation files ({} rows, CSV {:.1} MB, Arrow {:.1} MB)",
            self.sizes.e2e_rows,
            set.bytes as f64 / 1e6,
            std::fs::metadata(arrow).map(|m| m.len()).unwrap_or(0) as f64 / 1e6
        ));
        t.row(
            "CSV parse + validate, one pass",
            bytes_s / 1e6,
            "MB/s",
            "CPU time",
        );
        t.row(
            "CSV parse + validate, one pass",
            rows_s / 1e6,
            "M rows/s",
            "CPU time",
        );
        t.row(
            "convert CSV -> Arrow (child process)",
            conv.cpu_s,
            "s CPU",
            &format!("{:.3} s wall", conv.wall_s),
        );
        Ok(())
    }

    /// `navcal calibrate` of `obs` into `out` in a measured child process.
    fn calibrate(
        &self,
        set: &DataSet,
        obs: &Path,
        out: &Path,
        extra: &[&str],
    ) -> Result<ChildUsage> {
        let mut args: Vec<&OsStr> = vec![
            OsStr::new("bench"),
            OsStr::new("--measure-child"),
            OsStr::new("calibrate"),
            OsStr::new("--camera"),
            set.camera.as_os_str(),
            OsStr::new("--obs"),
            obs.as_os_str(),
            OsStr::new("--out"),
            out.as_os_str(),
            OsStr::new("--scratch-dir"),
            set.dir.as_os_str(),
        ];
        args.extend(extra.iter().map(OsStr::new));
        let (_, stdout) = run_child_capturing(&self.exe, &args).map_err(|e| anyhow!(e))?;
        ChildUsage::from_text(&stdout)
            .ok_or_else(|| anyhow!("navcal bench --measure-child printed no usage: {stdout:?}"))
    }

    /// The end-to-end calibrations (CSV and Arrow, 1 and N threads) and how far their
    /// answers are apart.
    fn end_to_end_table(&self, set: &DataSet, arrow: &Path) -> Result<EndToEnd> {
        let threads = self.a.threads.to_string();
        let runs: Vec<(&str, &Path, Vec<&str>)> = vec![
            ("CSV, 1 thread", &set.csv, vec!["--threads", "1"]),
            (
                "CSV, N threads",
                &set.csv,
                vec!["--threads", threads.as_str()],
            ),
            (
                "CSV, 1 thread, re-parse every pass (--no-spill)",
                &set.csv,
                vec!["--threads", "1", "--no-spill"],
            ),
            ("Arrow, 1 thread", arrow, vec!["--threads", "1"]),
            (
                "Arrow, N threads",
                arrow,
                vec!["--threads", threads.as_str()],
            ),
        ];
        let rows = self.sizes.e2e_rows;
        let t = Table::new(&format!(
            "End to end: `navcal calibrate` (stepwise, paper config) in a child process, {rows} rows"
        ));
        let mut outputs = Vec::new();
        let mut first_wall = None;
        for (name, input, extra) in &runs {
            let name = name.replace("N threads", &format!("{} threads", self.a.threads));
            let out = set.dir.join(format!("calib-{}.json", outputs.len()));
            let u = self.calibrate(set, input, &out, extra)?;
            first_wall.get_or_insert(u.wall_s);
            t.row(&format!("{name}: wall"), u.wall_s, "s", &load_note());
            t.row(&format!("{name}: CPU"), u.cpu_s, "s", "user + sys");
            t.row(
                &format!("{name}: throughput"),
                rows as f64 / u.wall_s / 1e6,
                "M rows/s",
                "wall",
            );
            t.row(
                &format!("{name}: peak RSS"),
                u.max_rss_bytes as f64 / 1e6,
                "MB",
                "",
            );
            outputs.push(out);
        }
        let reference = Calibration::read(&outputs[0])?;
        let worst = outputs[1..]
            .iter()
            .map(|p| Calibration::read(p).map(|c| max_relative_difference(&reference, &c)))
            .collect::<Result<Vec<f64>, _>>()?
            .into_iter()
            .fold(0.0f64, f64::max);
        t.row(
            "largest relative difference of any run's angles and coefficients from the first",
            worst,
            "",
            "",
        );
        Ok(EndToEnd {
            outputs,
            first_wall: first_wall.unwrap_or(f64::NAN),
        })
    }

    /// The numpy/scipy peer on the same file, against the end-to-end run and the solve
    /// alone.
    fn peer_table(&self, peer: &Path, set: &DataSet, e2e: &EndToEnd) -> Result<()> {
        let in_memory = navcal_io::observations::csv::read_all(&set.csv, self.synth.detector)?;
        let (solve_cpu, solve_wall) = solve_in_memory(&self.synth, &in_memory)?;
        drop(in_memory);
        let python = &self.a.python;
        let out = std::process::Command::new(python)
            .arg(peer)
            .arg("--obs")
            .arg(&set.csv)
            .arg("--camera")
            .arg(&set.camera)
            .arg("--navcal")
            .arg(&e2e.outputs[0])
            .output()
            .with_context(|| format!("running {python} {}", peer.display()))?;
        if !out.status.success() {
            bail!(
                "{} failed: {}",
                peer.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)
            .with_context(|| format!("reading {}'s JSON output", peer.display()))?;
        let num = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let t = Table::new(&format!(
            "Peer: numpy/scipy stepwise calibration on the same file ({} rows, wall clock, {})",
            self.sizes.e2e_rows,
            load_note()
        ));
        t.row("peer: load (numpy.loadtxt)", num("load_s"), "s", "");
        t.row(
            "peer: solve (least_squares + lstsq)",
            num("solve_s"),
            "s",
            "",
        );
        t.row("peer: total", num("total_s"), "s", "");
        t.row(
            "navcal: end to end (CSV, 1 thread)",
            e2e.first_wall,
            "s",
            "child process",
        );
        t.row(
            "navcal: solve alone, data in memory (1 thread)",
            solve_wall,
            "s",
            &format!("{solve_cpu:.3} s CPU"),
        );
        t.row(
            "ratio end to end (peer total / navcal)",
            num("total_s") / e2e.first_wall,
            "x",
            "",
        );
        t.row(
            "ratio solve alone (peer solve / navcal solve)",
            num("solve_s") / solve_wall,
            "x",
            "",
        );
        t.row(
            "agreement: external angles, max relative difference",
            num("max_rel_angles"),
            "",
            "",
        );
        t.row(
            "agreement: coefficients, max difference / largest coefficient of the axis",
            num("max_rel_coefficients_of_scale"),
            "",
            "",
        );
        Ok(())
    }

    /// Peak memory and wall time of the calibration at N = 10⁴, 10⁵, … up to the largest
    /// size (the end-to-end file reused at its size).
    fn memory_table(&self, set: &DataSet) -> Result<()> {
        let t = Table::new(
            "Peak memory of `navcal calibrate` against the number of observations (CSV, spilled, 1 thread)",
        );
        let mut sizes = Vec::new();
        let mut n = 10_000u64;
        while n <= self.sizes.max_rows {
            sizes.push(n);
            n = n.saturating_mul(10);
        }
        let mut first_rss = None;
        for &n in &sizes {
            let set_n = if n == self.sizes.e2e_rows {
                None
            } else {
                let dir = self.root.join(format!("n{n}"));
                Some(DataSet::write(&self.synth, &dir, n)?)
            };
            let (csv, dir) = match &set_n {
                Some(s) => (s.csv.clone(), s.dir.clone()),
                None => (set.csv.clone(), set.dir.clone()),
            };
            let u = self.calibrate(set, &csv, &dir.join("calib.json"), &["--threads", "1"])?;
            let rss = u.max_rss_bytes as f64 / 1e6;
            let base = *first_rss.get_or_insert(rss);
            t.row(
                &format!("N = {n}: peak RSS"),
                rss,
                "MB",
                &format!("{:.2}x of N = {}", rss / base, sizes[0]),
            );
            t.row(
                &format!("N = {n}: wall"),
                u.wall_s,
                "s",
                &format!("{:.3} s CPU", u.cpu_s),
            );
            if let Some(s) = set_n {
                std::fs::remove_dir_all(&s.dir).ok();
            }
        }
        Ok(())
    }
}

/// Fail at once, before any measurement, when the peer cannot run: the script must exist and
/// the interpreter must have what it imports (numpy, scipy, and tomllib of Python 3.11+).
fn check_peer(python: &str, peer: &Path) -> Result<()> {
    if !peer.is_file() {
        bail!("--peer {}: no such file", peer.display());
    }
    let out = std::process::Command::new(python)
        .args(["-c", "import numpy, scipy, tomllib"])
        .output()
        .with_context(|| format!("--peer needs a Python interpreter: running {python}"))?;
    if !out.status.success() {
        let why = String::from_utf8_lossy(&out.stderr);
        let why = why.trim().lines().last().unwrap_or("").to_string();
        bail!(
            "--peer needs Python 3.11+ with numpy and scipy, and {python} cannot import them ({why}); \
             install them with `{python} -m pip install -r docs/bench/requirements.txt` \
             (or choose another interpreter with --python)"
        );
    }
    Ok(())
}

/// Largest relative difference between two calibrations' angles and internal parameters.
fn max_relative_difference(a: &Calibration, b: &Calibration) -> f64 {
    let (ma, mb) = (a.mounting().as_array(), b.mounting().as_array());
    let (ia, ib) = (a.internal.values(), b.internal.values());
    ma.iter()
        .chain(&ia)
        .zip(mb.iter().chain(&ib))
        .map(|(x, y)| {
            let d = (x - y).abs();
            if d == 0.0 {
                0.0
            } else {
                d / x.abs().max(y.abs())
            }
        })
        .fold(
            if ia.len() == ib.len() {
                0.0
            } else {
                f64::INFINITY
            },
            f64::max,
        )
}

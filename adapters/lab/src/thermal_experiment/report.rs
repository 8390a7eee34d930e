//! The report of `experiment thermal`: the Markdown tables (the text docs/time-varying.md
//! pastes), `results.json`, one CSV per table and the SVG figures.

use super::*;

fn write(path: &Path, text: &str) -> Result<(), ExperimentError> {
    navcal_io::atomic::write_atomic(path, text)
        .map_err(|e| ExperimentError::Evaluation(format!("writing {}: {e}", path.display())))
}

fn plot_err(e: PlotError) -> ExperimentError {
    ExperimentError::Evaluation(e.to_string())
}

/// The report's Markdown tables (the text docs/time-varying.md pastes).
pub fn thermal_markdown(r: &ThermalReport) -> String {
    let mut md = String::new();
    comparison_section(&mut md, r);
    monte_carlo_section(&mut md, &r.monte_carlo);
    tracking_section(&mut md, r);
    separation_section(&mut md, r);
    md
}

/// "Constant against time-varying calibration": the first orbit's samples, the recovered
/// coefficients and the variance factors.
fn comparison_section(md: &mut String, r: &ThermalReport) {
    let d = r.scenario.drift.unwrap_or_default();
    let c = &r.comparison;
    let _ = writeln!(
        md,
        "## Constant against time-varying calibration\n\n\
         Focal-plane error (angle between calibrated and true line of sight, ADCS frame, over a \
         {g} × {g} pixel grid), arcsec, over the first orbit (seed {seed}; the statistics over \
         all {n} samples of the {o:.1} orbits):\n",
        g = r.grid,
        seed = r.scenario.seed,
        n = c.samples.len(),
        o = r.orbits,
    );
    let _ = writeln!(
        md,
        "| t (min) | T (°C) | constant RMS | constant max | time-varying RMS | time-varying max |\n|---:|---:|---:|---:|---:|---:|"
    );
    for s in c.samples.iter().take_while(|s| s.t_s < d.orbit_period_s) {
        let _ = writeln!(
            md,
            "| {:.1} | {:.1} | {:.2} | {:.2} | {:.3} | {:.3} |",
            s.t_s / 60.0,
            s.temp_c,
            s.constant_rms,
            s.constant_max,
            s.varying_rms,
            s.varying_max
        );
    }
    let _ = writeln!(
        md,
        "| all samples (RMS; worst max) | | **{:.2}** | {:.2} | **{:.3}** | {:.3} |\n",
        c.constant_rms, c.constant_worst, c.varying_rms, c.varying_worst
    );
    let _ = writeln!(
        md,
        "Recovered coefficients (seed {}, formal σ of the calibration):\n\n| coefficient | unit | truth | estimate | σ | z |\n|---|---|---:|---:|---:|---:|",
        r.scenario.seed
    );
    for k in &c.recovered {
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:.2} | {:.2} | {:+.2} |",
            k.name, k.unit, k.truth, k.estimate, k.formal_sigma, k.z
        );
    }
    let vf: Vec<String> = c
        .variance_factors
        .iter()
        .map(|(n, v)| format!("{n} {v:.2}"))
        .collect();
    let _ = writeln!(
        md,
        "\nA posteriori variance factor σ0² per stage (the formal σ are scaled by √σ0²): {}.",
        vf.join(", ")
    );
}

/// "Monte Carlo against the Cramér–Rao bound": the focal-plane ratio and one row per
/// coefficient.
fn monte_carlo_section(md: &mut String, m: &MonteCarlo) {
    let _ = writeln!(
        md,
        "\n## Monte Carlo against the Cramér–Rao bound of the augmented model\n\n\
         {} seeds; focal-plane RMS over the grid and the sample times; the bound over the {} \
         parameters the stages freed ({} unseen direction(s) dropped), coefficients included, \
         propagated to the same pixels and times.\n\n\
         | | arcsec |\n|---|---:|\n| Monte Carlo RMS | {:.4} |\n| Cramér–Rao bound | {:.4} |\n| ratio | **{:.3} ± {:.3}** |\n",
        m.runs,
        m.free.len(),
        m.dropped_directions,
        m.mc_rms,
        m.crb_rms,
        m.ratio,
        m.ratio_std_error
    );
    let _ = writeln!(
        md,
        "| coefficient | unit | truth | mean error | MC RMS | CRB σ | formal σ | MC / CRB |\n|---|---|---:|---:|---:|---:|---:|---:|"
    );
    for k in &m.coefficients {
        let _ = writeln!(
            md,
            "| {} | {} | {:.2} | {:+.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            k.name, k.unit, k.truth, k.mean_error, k.mc_rms, k.crb_sigma, k.formal_sigma, k.ratio
        );
    }
}

/// "Tracking: exponential forgetting": one row per forgetting factor beside its theory.
fn tracking_section(md: &mut String, r: &ThermalReport) {
    let d = r.scenario.drift.unwrap_or_default();
    let t = &r.tracking;
    let _ = writeln!(
        md,
        "\n## Tracking: exponential forgetting\n\n\
         Pitch, roll and yaw tracked ({} image(s) a batch, internal model held at the constant \
         calibration, per-image attitude term), the pitch's once-per-orbit term ({:.0}″) measured \
         after start-up (one orbit or five memories) by a fitted sinusoid: its gain and delay, \
         the RMS about it (noise), beside the exponential filter's theory; σ₁ = {:.2}″ (one \
         batch's pitch σ, from the tracker's steady-state information).\n\n\
         | λ | memory (batches) | gain | theory | delay (min) | theory | λ/(1−λ) (min) | noise ″ | theory ″ | error RMS ″ | formal σ ″ |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        t.batch_images,
        d.mounting_amplitude_arcsec[0],
        t.batch_sigma_arcsec
    );
    for k in &t.rows {
        let _ = writeln!(
            md,
            "| {} | {:.0} | {:.3} | {:.3} | {:.1} | {:.1} | {:.1} | {:.3} | {:.3} | {:.2} | {:.3} |",
            k.lambda,
            k.memory_batches,
            k.gain,
            k.gain_theory,
            k.delay_min,
            k.delay_theory_min,
            k.delay_approx_min,
            k.noise_arcsec,
            k.noise_theory_arcsec,
            k.error_rms_arcsec,
            k.formal_sigma_arcsec
        );
    }
}

/// "How many orbits separate …": the per-coefficient table, the amplitude's σ per number of
/// orbits and, per axis, where the amplitude is first detected.
fn separation_section(md: &mut String, r: &ThermalReport) {
    let s = &r.separation;
    let _ = writeln!(
        md,
        "\n## How many orbits separate an orbit-periodic misalignment from the attitude error\n\n\
         The time-varying calibration on the first N orbits (seed {}). Per Fourier coefficient: \
         the calibration's formal σ, the Cramér–Rao σ with the per-image attitude rotations \
         eliminated and with the attitude known, and ρ = √(1 − σ²_known/σ²), the multiple \
         correlation of the coefficient with the attitude rotations. Detected: the true \
         amplitude over {} formal σ of the amplitude.\n",
        r.scenario.seed, s.detect_sigmas
    );
    let _ = writeln!(
        md,
        "| orbits | images | coefficient | estimate ″ | formal σ ″ | CRB σ ″ | CRB σ, attitude known ″ | ρ |\n|---:|---:|---|---:|---:|---:|---:|---:|"
    );
    for row in &s.rows {
        for k in &row.coefficients {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {:+.2} | {:.2} | {:.2} | {:.3} | {:.3} |",
                row.orbits,
                row.images,
                k.name,
                k.estimate_arcsec,
                k.formal_sigma_arcsec,
                k.crb_sigma_arcsec,
                k.crb_sigma_known_attitude_arcsec,
                k.attitude_correlation
            );
        }
    }
    amplitude_table(md, s);
    detection_list(md, r);
}

/// The amplitude's σ per number of orbits, formal and Cramér–Rao, with its SNR.
fn amplitude_table(md: &mut String, s: &Separation) {
    let _ = writeln!(
        md,
        "\nσ of the amplitude, arcsec (true amplitude / σ), formal and Cramér–Rao:\n\n| orbits | pitch formal | pitch CRB | roll formal | roll CRB | yaw formal | yaw CRB |\n|---:|---:|---:|---:|---:|---:|---:|"
    );
    for row in &s.rows {
        let cell = |sd: f64, snr: f64| format!("{sd:.2} ({snr:.1})");
        let cells: Vec<String> = (0..3)
            .flat_map(|a| {
                [
                    cell(row.amplitude_sigma_arcsec[a], row.amplitude_snr[a]),
                    cell(row.amplitude_crb_sigma_arcsec[a], row.amplitude_crb_snr[a]),
                ]
            })
            .collect();
        let _ = writeln!(md, "| {} | {} |", row.orbits, cells.join(" | "));
    }
    let _ = writeln!(md);
}

/// Per axis: from how many orbits its true amplitude exceeds the detection threshold.
fn detection_list(md: &mut String, r: &ThermalReport) {
    let d = r.scenario.drift.unwrap_or_default();
    let s = &r.separation;
    for (a, name) in AXES.iter().enumerate() {
        let _ = writeln!(
            md,
            "- {name} ({:.0}″): over {:.0} formal σ from {} orbits ({:.1} with σ ∝ 1/√N from the longest run); over {:.0} Cramér–Rao σ from {} orbits ({:.1})",
            d.mounting_amplitude_arcsec[a],
            s.detect_sigmas,
            s.detected_at[a].map_or("none of the".to_string(), |n| n.to_string()),
            s.detected_extrapolated[a],
            s.detect_sigmas,
            s.detected_at_crb[a].map_or("none of the".to_string(), |n| n.to_string()),
            s.detected_extrapolated_crb[a]
        );
    }
}

/// The files of the report directory, in the order they are written (the order the CLI
/// lists them).
struct ReportFiles<'a> {
    out: &'a Path,
    files: Vec<PathBuf>,
}

impl ReportFiles<'_> {
    fn text(&mut self, name: &str, text: &str) -> Result<(), ExperimentError> {
        let p = self.out.join(name);
        write(&p, text)?;
        self.files.push(p);
        Ok(())
    }

    fn figure(
        &mut self,
        name: &str,
        draw: impl FnOnce(&Path) -> Result<(), PlotError>,
    ) -> Result<(), ExperimentError> {
        let p = self.out.join(name);
        draw(&p).map_err(plot_err)?;
        self.files.push(p);
        Ok(())
    }
}

/// Writes `report.md`, `results.json`, the tables as CSV and the figures into `out`;
/// returns the files.
pub fn write_thermal_report(
    r: &ThermalReport,
    out: &Path,
) -> Result<Vec<PathBuf>, ExperimentError> {
    std::fs::create_dir_all(out)
        .map_err(|e| ExperimentError::Evaluation(format!("{}: {e}", out.display())))?;
    let mut w = ReportFiles {
        out,
        files: Vec::new(),
    };
    w.text(
        "results.json",
        &navcal_io::nonfinite::to_string_pretty(r)
            .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}")),
    )?;
    w.text("error-vs-time.csv", &error_vs_time_csv(&r.comparison))?;
    w.text("monte-carlo.csv", &monte_carlo_csv(&r.monte_carlo))?;
    w.text("tracking.csv", &tracking_csv(&r.tracking))?;
    w.text("orbits.csv", &orbits_csv(&r.separation))?;
    w.figure("thermal-error.svg", |p| error_figure(&r.comparison, p))?;
    w.figure("thermal-mc.svg", |p| monte_carlo_figure(&r.monte_carlo, p))?;
    w.figure("thermal-track.svg", |p| track_figure(&r.tracking, p))?;
    w.figure("thermal-orbits.svg", |p| orbits_figure(r, p))?;
    let mut md = report_heading(r);
    md.push_str(&thermal_markdown(r));
    md.push_str("\n![error against time](thermal-error.svg)\n\n![Monte Carlo / bound](thermal-mc.svg)\n\n![tracker](thermal-track.svg)\n\n![orbits](thermal-orbits.svg)\n");
    w.text("report.md", &md)?;
    Ok(w.files)
}

/// `error-vs-time.csv`: every sample of both calibrations' focal-plane error.
fn error_vs_time_csv(c: &Comparison) -> String {
    let mut csv = String::from("t_s,temp_c,constant_rms_arcsec,constant_max_arcsec,varying_rms_arcsec,varying_max_arcsec\n");
    for s in &c.samples {
        let _ = writeln!(
            csv,
            "{},{:.4},{:.6},{:.6},{:.6},{:.6}",
            s.t_s, s.temp_c, s.constant_rms, s.constant_max, s.varying_rms, s.varying_max
        );
    }
    csv
}

/// `monte-carlo.csv`: the Monte Carlo table's coefficient rows.
fn monte_carlo_csv(m: &MonteCarlo) -> String {
    let mut csv = String::from(
        "coefficient,unit,truth,mean_error,mc_rms,crb_sigma,formal_sigma,mc_over_crb\n",
    );
    for k in &m.coefficients {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{}",
            k.name, k.unit, k.truth, k.mean_error, k.mc_rms, k.crb_sigma, k.formal_sigma, k.ratio
        );
    }
    csv
}

/// `tracking.csv`: the tracking table, one row per forgetting factor.
fn tracking_csv(t: &Tracking) -> String {
    let mut csv = String::from("lambda,memory_batches,gain,gain_theory,delay_min,delay_theory_min,delay_approx_min,noise_arcsec,noise_theory_arcsec,error_rms_arcsec,formal_sigma_arcsec\n");
    for k in &t.rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{}",
            k.lambda,
            k.memory_batches,
            k.gain,
            k.gain_theory,
            k.delay_min,
            k.delay_theory_min,
            k.delay_approx_min,
            k.noise_arcsec,
            k.noise_theory_arcsec,
            k.error_rms_arcsec,
            k.formal_sigma_arcsec
        );
    }
    csv
}

/// `orbits.csv`: the separation table, one row per number of orbits and coefficient.
fn orbits_csv(s: &Separation) -> String {
    let mut csv = String::from("orbits,images,coefficient,estimate_arcsec,formal_sigma_arcsec,crb_sigma_arcsec,crb_sigma_known_attitude_arcsec,attitude_correlation\n");
    for row in &s.rows {
        for k in &row.coefficients {
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{},{}",
                row.orbits,
                row.images,
                k.name,
                k.estimate_arcsec,
                k.formal_sigma_arcsec,
                k.crb_sigma_arcsec,
                k.crb_sigma_known_attitude_arcsec,
                k.attitude_correlation
            );
        }
    }
    csv
}

/// `thermal-error.svg`: both calibrations' RMS and max error against time.
fn error_figure(c: &Comparison, p: &Path) -> Result<(), PlotError> {
    let series = |f: fn(&TimeSample) -> f64| -> Vec<(f64, f64)> {
        c.samples.iter().map(|s| (s.t_s / 60.0, f(s))).collect()
    };
    let line = |name: &str, points, dashed, colour| Line {
        name: name.into(),
        points,
        dashed,
        markers: false,
        colour,
    };
    plot_lines(
        &[
            line("constant: RMS", series(|s| s.constant_rms), false, 3),
            line("constant: max", series(|s| s.constant_max), true, 3),
            line("time-varying: RMS", series(|s| s.varying_rms), false, 0),
            line("time-varying: max", series(|s| s.varying_max), true, 0),
        ],
        ("t (min)", false),
        ("focal-plane error (arcsec)", true),
        SeriesLabelPosition::MiddleRight,
        "Constant against time-varying calibration of a drifting camera",
        p,
    )
}

/// `thermal-mc.svg`: Monte Carlo / bound per coefficient and for the focal plane.
fn monte_carlo_figure(m: &MonteCarlo, p: &Path) -> Result<(), PlotError> {
    plot_bars(
        &m.coefficients
            .iter()
            .map(|k| k.name.clone())
            .chain(std::iter::once("focal plane".to_string()))
            .collect::<Vec<_>>(),
        &m.coefficients
            .iter()
            .map(|k| k.ratio)
            .chain(std::iter::once(m.ratio))
            .collect::<Vec<_>>(),
        false,
        "Monte Carlo RMS / Cramér–Rao σ",
        &format!(
            "Time-varying calibration, {} seeds, against the augmented bound",
            m.runs
        ),
        p,
    )
}

/// `thermal-track.svg`: the tracked pitch per figure λ against its truth.
fn track_figure(t: &Tracking, p: &Path) -> Result<(), PlotError> {
    let minutes = |v: &[(f64, f64)]| v.iter().map(|&(t, y)| (t / 60.0, y)).collect::<Vec<_>>();
    let mut lines = vec![Line {
        name: "truth".into(),
        points: minutes(&t.truth),
        dashed: true,
        markers: false,
        colour: 7,
    }];
    for (k, (lambda, s)) in t.series.iter().enumerate() {
        lines.push(Line {
            name: format!("tracked, λ = {lambda}"),
            points: minutes(s),
            dashed: false,
            markers: false,
            colour: k,
        });
    }
    plot_lines(
        &lines,
        ("t (min)", false),
        ("pitch − reference (arcsec)", false),
        SeriesLabelPosition::UpperRight,
        "Tracked pitch against its truth (exponential forgetting)",
        p,
    )
}

/// `thermal-orbits.svg`: per axis the amplitude's formal and Cramér–Rao σ against the
/// number of orbits, and the detection threshold.
fn orbits_figure(r: &ThermalReport, p: &Path) -> Result<(), PlotError> {
    let s = &r.separation;
    let mut lines = Vec::new();
    for (a, name) in AXES.iter().enumerate() {
        let pts: Vec<(f64, f64)> = s
            .rows
            .iter()
            .map(|row| (row.orbits as f64, row.amplitude_sigma_arcsec[a]))
            .collect();
        let amp = r
            .scenario
            .drift
            .unwrap_or_default()
            .mounting_amplitude_arcsec[a];
        lines.push(Line {
            name: format!("{name}: formal σ of the amplitude"),
            points: pts.clone(),
            dashed: false,
            markers: true,
            colour: a,
        });
        lines.push(Line {
            name: format!("{name}: Cramér–Rao σ"),
            points: s
                .rows
                .iter()
                .map(|row| (row.orbits as f64, row.amplitude_crb_sigma_arcsec[a]))
                .collect(),
            dashed: true,
            markers: true,
            colour: a,
        });
        lines.push(Line {
            name: format!("{name}: {amp:.0}″ / {:.0}", s.detect_sigmas),
            points: pts.iter().map(|q| (q.0, amp / s.detect_sigmas)).collect(),
            dashed: true,
            markers: false,
            colour: a,
        });
    }
    plot_lines(
        &lines,
        ("orbits", true),
        ("σ of the once-per-orbit amplitude (arcsec)", true),
        SeriesLabelPosition::LowerLeft,
        "Orbit-periodic mounting against the per-image attitude error",
        p,
    )
}

/// `report.md`'s title and the scenario paragraph above the tables.
fn report_heading(r: &ThermalReport) -> String {
    let d = r.scenario.drift.unwrap_or_default();
    format!(
        "# A drifting camera (`navcal experiment thermal`{})\n\n\
         The scenario: the paper's camera and sky, {} images ({} rows) one every {:.0} s \
         ({:.1} orbits of {:.0} min), the optics' temperature {:.0} ± {:.0} °C once per orbit, the \
         focal length {:.0} µm/K, the mounting {:?}″ once per orbit (phases {:?}°); centroid σ \
         {} px, attitude σ {}″ per image. {:.0} s.\n\n",
        if r.quick { " --quick" } else { "" },
        r.images,
        r.rows,
        d.image_interval_s,
        r.orbits,
        d.orbit_period_s / 60.0,
        d.temp_mean_c,
        d.temp_amplitude_k,
        d.focal_um_per_k,
        d.mounting_amplitude_arcsec,
        d.mounting_phase_deg,
        r.scenario.noise.centroid_sigma_px,
        r.scenario.noise.attitude_sigma_arcsec,
        r.seconds
    )
}

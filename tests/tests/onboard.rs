//! The onboard core (navcal-onboard, docs/onboard.md) against the host engine on the paper's
//! experiments (docs/spec.md §7): E1 (internal only from the true mounting), E2 (stepwise from
//! the initial values), E3 (external only on a new mounting, E2's internal model fixed), and
//! E1/E2 with navcal's attitude-aware weighting; plus the mounting's orbit harmonics. Same
//! scheme, same flags: the focal-plane maps of the two results agree to 1e-9″ — through the
//! core's Rust API here, and through its C API in `c_program_gives_the_hosts_answer`
//! (run by scripts/test.sh, which builds the C program).

use std::path::PathBuf;
use std::sync::OnceLock;

use navcal_estimator::{RobustLoss, Scheme, SliceSource};
use navcal_lab::experiment::{clone_serde, PaperConfig};
use navcal_models::camera::{CameraModel, ModelChoice, PointingPolynomial};
use navcal_models::dependence::{Basis, Conditions, Dependence, OrbitSeries};
use navcal_models::frames::Mounting;
use navcal_models::schemes;
use navcal_models::Observation;
use navcal_pipeline::{calibrate, starting_camera, CalibrateConfig, CalibrationRun};
use navcal_sim::evaluate::focal_plane_map;
use navcal_sim::simulate::simulate;

/// The agreement the issue asks for, arcsec on the focal-plane map.
const MAP_ARCSEC: f64 = 1e-9;

/// One of the paper's experiments: its observations, start and configuration.
struct Case {
    name: &'static str,
    obs: Vec<Observation>,
    mounting0: Mounting,
    camera0: Box<dyn CameraModel>,
    cfg: CalibrateConfig,
}

struct Paper {
    cases: Vec<Case>,
    ifov_rad: f64,
}

fn paper_cfg(paper: &PaperConfig, scheme: Scheme, navcal: bool) -> CalibrateConfig {
    CalibrateConfig {
        scheme,
        model: ModelChoice::polynomial(paper.degree),
        solver: clone_serde(&paper.solver),
        centroid_sigma_px: navcal.then_some(paper.navcal_centroid_sigma_px),
        centroid_sigma_from_file: false,
        attitude_sigma_arcsec: navcal.then_some(paper.navcal_attitude_sigma_arcsec),
        robust: RobustLoss::None,
        screen: false,
        dependence: Dependence::default(),
    }
}

/// The paper's simulations (built once: the catalog has 2.5 million stars).
fn paper() -> &'static Paper {
    static PAPER: OnceLock<Paper> = OnceLock::new();
    PAPER.get_or_init(|| {
        let p = PaperConfig::parse(PaperConfig::DEFAULT_TOML, "paper.toml").unwrap();
        let catalog = p.scenario.catalog.build().unwrap();
        let sim = simulate(&p.scenario, &catalog).unwrap();
        let obs = sim.calibration_observations();
        let ground = sim.truth.ground;
        let true_m = sim.truth.true_mounting();
        let camera0 =
            starting_camera(ground.model().as_ref(), ModelChoice::polynomial(p.degree)).unwrap();
        let case = |name, scheme: Scheme, m0: Mounting, navcal| Case {
            name,
            obs: obs.clone(),
            mounting0: m0,
            camera0: camera0.clone_box(),
            cfg: paper_cfg(&p, scheme, navcal),
        };
        let mut cases = vec![
            case("E1", schemes::internal_only(), true_m, false),
            case("E2", schemes::stepwise(1), ground.mounting(), false),
            case("E1-navcal", schemes::internal_only(), true_m, true),
            case("E2-navcal", schemes::stepwise(1), ground.mounting(), true),
        ];
        // E3: new images of the new mounting, external only from table 4's start with
        // E2's internal model (the host's E2 result, the same start for both engines).
        let e2 = &cases[1];
        let e2_run = calibrate(
            &e2.mounting0,
            e2.camera0.as_ref(),
            SliceSource::new(&e2.obs),
            &e2.cfg,
        )
        .unwrap();
        let mut s3 = p.scenario;
        s3.seed = p.e3_seed;
        s3.camera.mounting = p.e3_true_mounting;
        let obs3 = simulate(&s3, &catalog).unwrap().calibration_observations();
        cases.push(Case {
            name: "E3",
            obs: obs3,
            mounting0: p.e3_start_mounting.mounting(),
            camera0: e2_run.internal.clone_box(),
            cfg: paper_cfg(&p, schemes::external_only(), false),
        });
        Paper {
            cases,
            ifov_rad: ground.ifov_rad(),
        }
    })
}

/// Largest difference of the two runs' focal-plane maps (docs/spec.md §6), arcsec.
fn map_difference(a: &dyn CameraModel, am: &Mounting, b: &dyn CameraModel, bm: &Mounting) -> f64 {
    focal_plane_map(a, am, b, bm, paper().ifov_rad, 8)
        .unwrap()
        .stats
        .max_arcsec
}

fn host(c: &Case) -> CalibrationRun {
    calibrate(
        &c.mounting0,
        c.camera0.as_ref(),
        SliceSource::new(&c.obs),
        &c.cfg,
    )
    .unwrap()
}

fn onboard(c: &Case) -> CalibrationRun {
    let mut src = SliceSource::new(&c.obs);
    navcal_onboard::host::calibrate(&c.mounting0, c.camera0.as_ref(), &mut src, &c.cfg).unwrap()
}

#[test]
fn the_core_gives_the_hosts_answer_on_the_papers_experiments() {
    for c in &paper().cases {
        let (h, o) = (host(c), onboard(c));
        let d = map_difference(
            o.internal.as_ref(),
            &o.mounting,
            h.internal.as_ref(),
            &h.mounting,
        );
        println!("{}: focal-plane map difference {d:.3e} arcsec", c.name);
        assert!(d <= MAP_ARCSEC, "{}: {d:e} arcsec", c.name);
        // The same stopping rule stopped the same stages after as many iterations.
        assert_eq!(h.summary.stages.len(), o.summary.stages.len(), "{}", c.name);
        for ((hn, hs), (on, os)) in h.summary.stages.iter().zip(&o.summary.stages) {
            assert_eq!(hn, on);
            assert_eq!(hs.iterations, os.iterations, "{}/{hn}", c.name);
            assert_eq!(hs.passes, os.passes, "{}/{hn}", c.name);
            assert_eq!(hs.rows, os.rows, "{}/{hn}", c.name);
            assert!(hs.termination.is_converged() && os.termination.is_converged());
            let rel = (hs.final_cost - os.final_cost).abs() / hs.final_cost;
            assert!(
                rel < 1e-9,
                "{}/{hn}: cost {} vs {}",
                c.name,
                hs.final_cost,
                os.final_cost
            );
        }
    }
}

#[test]
fn the_cores_orbit_harmonics_give_the_hosts_answer() {
    let base = &paper().cases[1];
    // Images a minute apart (a quarter of the paper's thousand images an orbit), the
    // mounting with one orbit harmonic per angle.
    let obs: Vec<Observation> = base
        .obs
        .iter()
        .map(|o| Observation {
            t: Some(o.image as f64 * 60.0),
            ..*o
        })
        .collect();
    let mut terms = std::collections::BTreeMap::new();
    terms.insert(
        "mounting".to_string(),
        Basis {
            orbit: Some(OrbitSeries {
                period_s: 5400.0,
                harmonics: 1,
                t0_s: 0.0,
            }),
            ..Basis::default()
        },
    );
    let cfg = CalibrateConfig {
        dependence: Dependence { terms },
        ..paper_cfg_stepwise()
    };
    let c = Case {
        name: "E2-orbit",
        obs,
        mounting0: base.mounting0,
        camera0: base.camera0.clone_box(),
        cfg,
    };
    let (h, o) = (host(&c), onboard(&c));
    assert_eq!(h.coefficients.len(), 6);
    for t in [0.0, 1350.0, 2700.0, 4000.0] {
        let at = Conditions {
            t: Some(t),
            temp_c: None,
        };
        let (hm, hc) = h.at(at).unwrap();
        let (om, oc) = o.at(at).unwrap();
        let d = map_difference(oc.as_ref(), &om, hc.as_ref(), &hm);
        println!("E2-orbit at t = {t} s: focal-plane map difference {d:.3e} arcsec");
        assert!(d <= MAP_ARCSEC, "t = {t}: {d:e} arcsec");
    }
    for ((hn, hs), (_, os)) in h.summary.stages.iter().zip(&o.summary.stages) {
        assert_eq!(hs.iterations, os.iterations, "{hn}");
    }
}

#[test]
fn the_core_orders_the_polynomials_terms_as_the_host() {
    let host: Vec<(usize, usize)> = navcal_models::camera::polynomial::EXPONENTS
        .iter()
        .map(|&(i, j)| (i as usize, j as usize))
        .collect();
    assert_eq!(host, navcal_onboard::polynomial::EXPONENTS.to_vec());
}

fn paper_cfg_stepwise() -> CalibrateConfig {
    let p = PaperConfig::parse(PaperConfig::DEFAULT_TOML, "paper.toml").unwrap();
    paper_cfg(&p, schemes::stepwise(1), false)
}

/// The feed file the C program replays (format in onboard/c/replay.c).
fn write_feed(c: &Case, path: &std::path::Path) {
    let plan = navcal_onboard::host::plan(c.camera0.as_ref(), &c.cfg).unwrap();
    let poly = c
        .camera0
        .as_any()
        .downcast_ref::<PointingPolynomial>()
        .unwrap();
    let k = plan.config;
    let mut out = format!(
        "navcal-onboard-feed 1\n{} {}\n{} {} {} {}\n{:?} {:?} {:?} {:?} {:?} {:?} {:?}\n",
        plan.degree,
        plan.harmonics,
        k.width,
        k.height,
        k.stages,
        k.max_iterations,
        k.sigma_t,
        k.attitude_sigma_rad,
        k.step_tolerance,
        k.cost_tolerance,
        k.gate_k,
        k.orbit_period_s,
        k.orbit_t0_s
    );
    let m = c.mounting0.as_array();
    let nums = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    out += &format!("{}\n{}\n{}\n\n", nums(&m), nums(&poly.ax), nums(&poly.ay));
    out += &format!("stars {}\n", c.obs.len());
    for o in &c.obs {
        let s = navcal_onboard::host::star(o);
        out += &format!(
            "{} {} {} {}\n",
            s.image,
            nums(&s.q),
            nums(&s.v),
            nums(&[s.s, s.l, s.t])
        );
    }
    std::fs::write(path, out).unwrap();
}

/// The numbers after `key` on the program's output line that starts with it.
fn line<'a>(out: &'a str, key: &str) -> Vec<&'a str> {
    out.lines()
        .find(|l| l.split_whitespace().next() == Some(key))
        .unwrap_or_else(|| panic!("no `{key}` line in:\n{out}"))
        .split_whitespace()
        .skip(1)
        .collect()
}

fn numbers(out: &str, key: &str) -> Vec<f64> {
    line(out, key).iter().map(|v| v.parse().unwrap()).collect()
}

#[test]
#[ignore = "needs the C program built from the staticlib: scripts/test.sh builds it and sets NAVCAL_ONBOARD_C_REPLAY"]
fn c_program_gives_the_hosts_answer() {
    let exe = PathBuf::from(
        std::env::var("NAVCAL_ONBOARD_C_REPLAY")
            .expect("NAVCAL_ONBOARD_C_REPLAY names the program"),
    );
    let dir = tempfile::tempdir().unwrap();
    for c in &paper().cases {
        let feed = dir.path().join(format!("{}.feed", c.name));
        write_feed(c, &feed);
        let o = std::process::Command::new(&exe)
            .arg(&feed)
            .output()
            .unwrap();
        let out = String::from_utf8_lossy(&o.stdout).into_owned();
        assert!(
            o.status.success(),
            "{}: {out}\n{}",
            c.name,
            String::from_utf8_lossy(&o.stderr)
        );
        println!("{}:\n{out}", c.name);
        // The C structs have the Rust layout.
        let sizes = line(&out, "sizes");
        use navcal_onboard::engine::{Config, StageHealth, Star};
        use navcal_onboard::ffi::{NavcalResult, NavcalStart};
        let want = [
            ("config", std::mem::size_of::<Config>()),
            ("star", std::mem::size_of::<Star>()),
            ("health", std::mem::size_of::<StageHealth>()),
            ("result", std::mem::size_of::<NavcalResult>()),
            ("start", std::mem::size_of::<NavcalStart>()),
        ];
        for (k, (name, size)) in want.iter().enumerate() {
            assert_eq!(sizes[2 * k], *name);
            assert_eq!(sizes[2 * k + 1].parse::<usize>().unwrap(), *size, "{name}");
        }
        let h = host(c);
        let m = numbers(&out, "mounting");
        let mounting = Mounting::from_array(&m);
        let poly = h
            .internal
            .as_any()
            .downcast_ref::<PointingPolynomial>()
            .unwrap();
        let camera = PointingPolynomial::from_scaled(
            poly.detector,
            poly.degree,
            numbers(&out, "ax"),
            numbers(&out, "ay"),
        )
        .unwrap();
        let d = map_difference(&camera, &mounting, h.internal.as_ref(), &h.mounting);
        println!("{} (C): focal-plane map difference {d:.3e} arcsec", c.name);
        assert!(d <= MAP_ARCSEC, "{}: {d:e} arcsec", c.name);
    }
}

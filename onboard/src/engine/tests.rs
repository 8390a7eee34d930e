//! The state machine on noise-free and noisy synthetic stars, and misuse as a status.

use super::*;
use crate::rotation::transpose;

/// A deterministic stream in [0, 1) (no dependency for a unit test).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

const TRUE_M: [f64; 3] = [0.52, 0.35, 0.26];

fn true_poly() -> ([f64; 10], [f64; 10]) {
    let mut ax = [0.0; 10];
    let mut ay = [0.0; 10];
    // A 1024 px detector at ~2000 px focal length, some distortion.
    ax[1] = -0.256;
    ay[2] = -0.256;
    ax[8] = 2e-4;
    ay[9] = -1.5e-4;
    ax[0] = 1e-4;
    (ax, ay)
}

/// Stars of `images` images seen by the true camera, with centroid noise `noise_px`
/// and one outlier every 97th star when `outliers`.
fn stars(images: u64, noise_px: f64, outliers: bool) -> Vec<Star> {
    let sc = Scaling::new(1024, 1024).unwrap();
    let (ax, ay) = true_poly();
    let (m, _) = mounting(&TRUE_M);
    let mut rng = Lcg(7);
    let mut out = Vec::new();
    for image in 0..images {
        let mut q = [
            rng.next() - 0.5,
            rng.next() - 0.5,
            rng.next() - 0.5,
            rng.next() - 0.5,
        ];
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        q.iter_mut().for_each(|v| *v /= n);
        let a = attitude(&q).unwrap();
        for _ in 0..20 {
            let (s, l) = (rng.next() * 1023.0, rng.next() * 1023.0);
            let mono = sc.monomials::<10>(s, l);
            let u = [-dot(&ax, &mono), -dot(&ay, &mono), 1.0];
            let w = apply(&transpose(&m), &u);
            let v = apply(&transpose(&a), &w);
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let mut ds = (rng.next() - 0.5) * noise_px * 3.46;
            if outliers && out.len() % 97 == 5 {
                ds += 40.0;
            }
            out.push(Star {
                image,
                q,
                v: v.map(|x| x / n),
                s: s + ds,
                l: l + (rng.next() - 0.5) * noise_px * 3.46,
                t: image as f64 * 10.0,
            });
        }
    }
    out
}

fn run(cal: &mut Degree3, stars: &[Star]) -> (Status, u32) {
    let mut passes = 0;
    loop {
        assert_eq!(cal.begin_pass(), Status::Ok);
        for s in stars {
            cal.add_star(s);
        }
        passes += 1;
        let st = cal.end_pass();
        if st != Status::Continue {
            return (st, passes);
        }
    }
}

fn start(cfg: Config) -> Degree3 {
    let (mut ax, mut ay) = true_poly();
    ax[1] *= 1.01;
    ay[2] *= 0.99;
    ax[8] = 0.0;
    ay[9] = 0.0;
    Degree3::new(cfg, [0.521, 0.349, 0.261], ax, ay, &[]).unwrap()
}

#[test]
fn stepwise_recovers_the_mounting_and_polynomial_of_noise_free_stars() {
    let stars = stars(60, 0.0, false);
    let mut cal = start(Config::paper(1024, 1024));
    let (st, passes) = run(&mut cal, &stars);
    assert_eq!(st, Status::Done);
    let he = cal.health(Step::External);
    let hi = cal.health(Step::Internal);
    assert!(
        he.converged() && hi.converged(),
        "{} {}",
        he.state,
        hi.state
    );
    // The internal step is linear: its one pass answers every iteration.
    assert_eq!(hi.passes, 1);
    assert_eq!(passes, he.passes + 1);
    assert_eq!((he.stars_used, he.rank, hi.rank), (1200, 3, 20));
    // With the internal model wrong the external step absorbs what it can; the cubic
    // then fits the rest up to the perspective terms a rotation leaves (< 0.002").
    assert!(hi.rms < 1e-8, "{}", hi.rms);
    assert!(he.rms > 1e-5, "{}", he.rms);
}

#[test]
fn the_attitude_term_and_the_gate_run_and_report() {
    let stars = stars(60, 0.3, true);
    let mut cfg = Config::paper(1024, 1024);
    cfg.sigma_t = 0.3 / 2000.0;
    cfg.attitude_sigma_rad = (3.0f64 / 3600.0).to_radians();
    cfg.gate_k = 5.0;
    let mut cal = start(cfg);
    let (st, _) = run(&mut cal, &stars);
    assert_eq!(st, Status::Done);
    let hi = cal.health(Step::Internal);
    assert!(hi.converged());
    // 1200 stars, one outlier in 97: the gate removes them after the first pass.
    assert_eq!(hi.stars_rejected, 13, "{hi:?}");
    assert_eq!(hi.stars_used + hi.stars_rejected, 1200);
    // Whitened by the true noise, the RMS per row is ~1 with the outliers out.
    assert!(hi.rms > 0.5 && hi.rms < 1.5, "{}", hi.rms);
    let (ax, _) = cal.coefficients();
    assert!((ax[1] - true_poly().0[1]).abs() < 2e-4 * 0.256, "{}", ax[1]);
}

#[test]
fn misuse_is_a_status_never_a_panic() {
    let mut cfg = Config::paper(1024, 1024);
    cfg.max_iterations = 0;
    assert_eq!(
        Degree3::new(cfg, [0.0; 3], [0.0; 10], [0.0; 10], &[]).err(),
        Some(Status::BadConfig)
    );
    let mut cal = start(Config::paper(1024, 1024));
    assert_eq!(cal.end_pass(), Status::BadState);
    let s = stars(1, 0.0, false)[0];
    assert_eq!(cal.add_star(&s), Status::BadState);
    assert_eq!(cal.begin_pass(), Status::Ok);
    let behind = Star {
        v: s.v.map(|x| -x),
        ..s
    };
    assert_eq!(cal.add_star(&behind), Status::BehindCamera);
    assert_eq!(cal.add_star(&Star { q: [0.0; 4], ..s }), Status::BadStar);
    assert_eq!(cal.end_pass(), Status::TooFewStars);
    assert_eq!(cal.step(), None);
    assert_eq!(cal.begin_pass(), Status::BadState);
    // Harmonics without a time are bad stars; a period of 0 a bad configuration.
    let mut cfg = Config::paper(1024, 1024);
    assert_eq!(
        Degree3Orbit1::new(cfg, [0.0; 3], [0.0; 10], [0.0; 10], &[0.0; 6]).err(),
        Some(Status::BadConfig)
    );
    cfg.orbit_period_s = 5400.0;
    let mut h = Degree3Orbit1::new(cfg, TRUE_M, true_poly().0, true_poly().1, &[0.0; 6]).unwrap();
    assert_eq!(h.begin_pass(), Status::Ok);
    assert_eq!(h.add_star(&Star { t: f64::NAN, ..s }), Status::BadStar);
    assert_eq!(h.add_star(&s), Status::Ok);
}

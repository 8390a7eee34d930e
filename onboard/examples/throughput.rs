//! The internal step's throughput on one core (docs/onboard.md "Throughput"): star updates
//! per second of `add_star` in the degree-3 internal pass (the shared-block fold), on a
//! synthetic pass of 100 000 stars in 5 000 images, best of several repeats, timed in the
//! thread's CPU time (so the other processes of a shared machine do not count; its caches
//! and hyperthread siblings still do). Exits 1 below the target of 20 M star updates per
//! second, so scripts/test.sh fails on a regression.
//!
//! `cargo run --release -p navcal-onboard --example throughput [-- TARGET_MSTARS_PER_S]`

use navcal_onboard::{Config, Degree3, Star, Status, STAGES_INTERNAL};

const TARGET: f64 = 20.0;

fn stars() -> Vec<Star> {
    let mut seed = 12345u64;
    let mut next = move || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut out = Vec::with_capacity(100_000);
    for image in 0..5000u64 {
        // Boresight near the ADCS frame's z: the stars are in front of the camera.
        let q = [1.0, 1e-3 * next(), 1e-3 * next(), 1e-3 * next()];
        for _ in 0..20 {
            let (x, y) = (0.1 * (next() - 0.5), 0.1 * (next() - 0.5));
            let n = (1.0 + x * x + y * y).sqrt();
            out.push(Star {
                image,
                q,
                v: [x / n, y / n, 1.0 / n],
                s: 1023.0 * next(),
                l: 1023.0 * next(),
                t: 0.0,
            });
        }
    }
    out
}

/// CPU time of the calling thread, s.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write; the clock id is a constant.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    assert_eq!(rc, 0, "clock_gettime(CLOCK_THREAD_CPUTIME_ID)");
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn main() {
    let target: f64 = std::env::args()
        .nth(1)
        .and_then(|a| a.parse().ok())
        .unwrap_or(TARGET);
    let stars = stars();
    let mut cfg = Config::paper(1024, 1024);
    cfg.stages = STAGES_INTERNAL;
    let mut ax = [0.0; 10];
    let mut ay = [0.0; 10];
    ax[1] = -0.256;
    ay[2] = -0.256;
    let mut best = f64::INFINITY;
    for _ in 0..60 {
        let mut cal = Degree3::new(cfg, [0.0; 3], ax, ay, &[]).expect("a valid configuration");
        assert_eq!(cal.begin_pass(), Status::Ok);
        let t0 = thread_cpu_s();
        for s in &stars {
            let st = cal.add_star(std::hint::black_box(s));
            debug_assert_eq!(st, Status::Ok);
        }
        best = best.min(thread_cpu_s() - t0);
        assert_eq!(
            cal.health(navcal_onboard::Step::Internal).stars_used,
            stars.len() as u64
        );
        std::hint::black_box(cal.end_pass());
    }
    let rate = stars.len() as f64 / best / 1e6;
    println!(
        "internal step (degree 3): {rate:.1} M star updates/s on one core ({:.1} ns per star; target {target} M/s)",
        1e3 / rate
    );
    if rate < target {
        eprintln!("throughput below the target of {target} M star updates/s");
        std::process::exit(1);
    }
}

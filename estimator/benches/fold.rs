//! Fold throughput (targets: internal fold ≥ 50 M observations/s/core, external
//! ≥ 20 M/s/core). Measures the accumulators only, on precomputed rows, so the figures are
//! the ceiling the problems' own residual/Jacobian evaluation adds to.
//!
//! Time is the benchmark thread's CPU time (`CLOCK_THREAD_CPUTIME_ID`), not wall time, so
//! "per core" holds on a machine shared with other work (off Linux: wall time).
//!
//! `cargo bench -p navcal-estimator --bench fold`

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use navcal_estimator::{NormalEquations, SharedBlockNormals};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const BATCH: usize = 16_384;

/// CPU time of the calling thread, ns.
struct CpuTime;

#[cfg(target_os = "linux")]
fn thread_cpu_ns() -> Option<u64> {
    #[repr(C)]
    struct Timespec {
        tv_sec: i64,
        tv_nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    const CLOCK_THREAD_CPUTIME_ID: i32 = 3;
    let mut ts = Timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec (two 64-bit fields on 64-bit Linux).
    let rc = unsafe { clock_gettime(CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    (rc == 0).then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
}

#[cfg(not(target_os = "linux"))]
fn thread_cpu_ns() -> Option<u64> {
    None
}

fn now_ns() -> u64 {
    thread_cpu_ns().unwrap_or_else(|| {
        use std::time::{SystemTime, UNIX_EPOCH};
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos() as u64)
            .unwrap_or(0)
    })
}

impl Measurement for CpuTime {
    type Intermediate = u64;
    type Value = u64;

    fn start(&self) -> u64 {
        now_ns()
    }
    fn end(&self, start: u64) -> u64 {
        now_ns().saturating_sub(start)
    }
    fn add(&self, a: &u64, b: &u64) -> u64 {
        a + b
    }
    fn zero(&self) -> u64 {
        0
    }
    fn to_f64(&self, v: &u64) -> f64 {
        *v as f64
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &NsFormatter
    }
}

struct NsFormatter;

impl ValueFormatter for NsFormatter {
    fn scale_values(&self, ns: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = if ns < 1e3 {
            (1.0, "ns")
        } else if ns < 1e6 {
            (1e-3, "µs")
        } else if ns < 1e9 {
            (1e-6, "ms")
        } else {
            (1e-9, "s")
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }

    fn scale_throughputs(
        &self,
        _typical: f64,
        throughput: &Throughput,
        values: &mut [f64],
    ) -> &'static str {
        let n = match *throughput {
            Throughput::Bytes(b) | Throughput::BytesDecimal(b) => b,
            Throughput::Elements(e) => e,
        } as f64;
        // Always millions per second, so figures compare at a glance.
        values.iter_mut().for_each(|v| *v = n * 1e9 / *v / 1e6);
        "M/s (CPU time)"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn rows(n: usize, seed: u64) -> Vec<(Vec<f64>, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..BATCH)
        .map(|_| {
            (
                (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect(),
                rng.gen_range(-1.0..1.0),
            )
        })
        .collect()
}

fn normal_equations(c: &mut Criterion<CpuTime>) {
    let mut g = c.benchmark_group("normal_equations_add_row");
    g.throughput(Throughput::Elements(BATCH as u64));
    for n in [3usize, 20] {
        let data = rows(n, n as u64);
        g.bench_with_input(BenchmarkId::new("rows", n), &data, |b, data| {
            b.iter(|| {
                let mut acc = NormalEquations::new(n);
                for (j, r) in data {
                    acc.add_row(black_box(j), *r, 1.0);
                }
                black_box(acc)
            })
        });
    }
    // The external step's observation: two rows of three parameters.
    let data = rows(6, 99);
    g.bench_with_input(BenchmarkId::new("external_obs_2x3", 3), &data, |b, data| {
        b.iter(|| {
            let mut acc = NormalEquations::new(3);
            for (j, r) in data {
                acc.add_row(black_box(&j[..3]), *r, 1.0);
                acc.add_row(black_box(&j[3..]), -*r, 1.0);
                acc.count_observation();
            }
            black_box(acc)
        })
    });
    g.finish();
}

fn shared_block(c: &mut Criterion<CpuTime>) {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let data: Vec<([f64; 10], [f64; 2])> = (0..BATCH)
        .map(|_| {
            let (x, y): (f64, f64) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            (
                [
                    1.0,
                    x,
                    y,
                    x * x,
                    x * y,
                    y * y,
                    x * x * x,
                    x * x * y,
                    x * y * y,
                    y * y * y,
                ],
                [rng.gen_range(-1e-3..1e-3), rng.gen_range(-1e-3..1e-3)],
            )
        })
        .collect();
    let mut g = c.benchmark_group("shared_block_add");
    g.throughput(Throughput::Elements(BATCH as u64));
    g.bench_function("m10_k2", |b| {
        b.iter(|| {
            let mut acc = SharedBlockNormals::new(10, 2);
            for (m, r) in &data {
                acc.add(black_box(m), r, 1.0);
            }
            black_box(acc)
        })
    });
    // The same observations through the general 20×20 path, for comparison.
    g.bench_function("general_20x20_two_rows", |b| {
        b.iter(|| {
            let mut acc = NormalEquations::new(20);
            let mut j = [0.0; 20];
            for (m, r) in &data {
                j[..10].copy_from_slice(m);
                j[10..].iter_mut().for_each(|v| *v = 0.0);
                acc.add_row(black_box(&j), r[0], 1.0);
                j[10..].copy_from_slice(m);
                j[..10].iter_mut().for_each(|v| *v = 0.0);
                acc.add_row(black_box(&j), r[1], 1.0);
                acc.count_observation();
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(CpuTime);
    targets = normal_equations, shared_block
}
criterion_main!(benches);

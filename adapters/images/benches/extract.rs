//! Extraction throughput on a 1024 × 1024 frame (docs/benchmarks.md "Star extraction"):
//! the background map alone, the detection path (background, subtraction, defect cleaning,
//! matched filter, thresholding and connected components — everything before centroiding),
//! and the whole extraction with either centroider. Throughput is in pixels, so criterion's
//! "elem/s" is the megapixel rate the targets are stated in. Time is the CPU time of the
//! measuring thread (`CLOCK_THREAD_CPUTIME_ID`), not the wall clock: the machine is shared,
//! and the CPU time is what one core spends on a frame whatever else runs.
//!
//!     cargo bench -p navcal-images --bench extract

use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use navcal_images::extract::detect::{self, DetectSettings};
use navcal_images::extract::psf::pixel_fraction;
use navcal_images::extract::{extract, Background, Centroider, ExtractOptions};
use navcal_images::Image;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const W: usize = 1024;
const H: usize = 1024;

/// A seeded frame: sky 100 ADU with σ 10 ADU of noise and 60 stars of σ 1.2 px, flux
/// 1 000–50 000 ADU (SNR about 15 to 700), rounded to 16-bit values like a camera's.
fn frame() -> Image {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let noise = Normal::new(100.0f64, 10.0).unwrap();
    let mut px: Vec<f64> = (0..W * H).map(|_| noise.sample(&mut rng)).collect();
    for _ in 0..60 {
        let (s0, l0) = (
            rng.gen_range(10.0..W as f64 - 10.0),
            rng.gen_range(10.0..H as f64 - 10.0),
        );
        let flux = 10f64.powf(rng.gen_range(3.0..4.7));
        for l in (l0 as usize - 6)..=(l0 as usize + 6) {
            for s in (s0 as usize - 6)..=(s0 as usize + 6) {
                px[l * W + s] += flux * pixel_fraction(s as f64, l as f64, s0, l0, 1.2);
            }
        }
    }
    let px = px
        .into_iter()
        .map(|v| v.round().clamp(0.0, 65535.0) as f32)
        .collect();
    Image::new(W, H, px).unwrap()
}

/// CPU time of the calling thread, ns.
struct ThreadCpu;

fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

impl Measurement for ThreadCpu {
    type Intermediate = u64;
    type Value = u64;
    fn start(&self) -> u64 {
        thread_cpu_ns()
    }
    fn end(&self, i: u64) -> u64 {
        thread_cpu_ns() - i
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
        &CpuFormatter
    }
}

/// Prints CPU nanoseconds as ms, and throughput in Mpx/s of CPU time.
struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, _typical: f64, values: &mut [f64]) -> &'static str {
        values.iter_mut().for_each(|v| *v /= 1e6);
        "ms CPU"
    }
    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let n = match t {
            Throughput::Elements(n) | Throughput::Bytes(n) | Throughput::BytesDecimal(n) => *n,
        };
        // values are ns per iteration: n / (v·1e-9) / 1e6 elements per CPU second.
        values.iter_mut().for_each(|v| *v = n as f64 / *v * 1e3);
        "Mpx/s CPU"
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

fn bench(c: &mut Criterion<ThreadCpu>) {
    let img = frame();
    let opts = ExtractOptions {
        psf_sigma_px: 1.2,
        ..ExtractOptions::default()
    };
    let mut g = c.benchmark_group("extract 1024x1024");
    g.throughput(Throughput::Elements((W * H) as u64));
    g.sample_size(20);
    g.bench_function("background map", |b| {
        b.iter(|| Background::estimate(&img, opts.tile))
    });
    let settings = DetectSettings {
        threshold_sigma: opts.threshold_sigma,
        min_area: opts.min_area,
        psf_sigma_px: opts.psf_sigma_px,
        deblend_sigma: opts.deblend_sigma,
    };
    g.bench_function("detection path", |b| {
        b.iter(|| {
            let bg = Background::estimate(&img, opts.tile);
            detect::run(&img, &bg, &settings)
        })
    });
    for centroider in [Centroider::Weighted, Centroider::Psf] {
        let o = ExtractOptions {
            centroider,
            ..opts.clone()
        };
        g.bench_with_input(
            BenchmarkId::new("whole extraction", format!("{centroider:?}")),
            &o,
            |b, o| b.iter(|| extract(&img, o).unwrap()),
        );
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = bench
}
criterion_main!(benches);

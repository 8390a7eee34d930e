//! Observation CSV throughput (target: ≥ 300 MB/s on one core): one streaming
//! pass over a generated 10⁶-row file of full-precision values (as the simulator writes
//! them), reported in bytes/s and rows/s.
//!
//! `cargo bench -p navcal-io --bench csv` (set NAVCAL_BENCH_ROWS to change the size).

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use navcal_estimator::ObservationSource;
use navcal_io::observations::csv::ObservationFile;
use navcal_io::observations::row::ObsRow;
use navcal_io::observations::writer::{ObservationWriter, OutputColumns};
use navcal_models::frames::paper_detector;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn generate(path: &std::path::Path, rows: usize, velocity: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let columns = OutputColumns {
        velocity,
        star_id: true,
        mag: true,
        centroid_sigma: false,
        t: false,
        temp_c: false,
    };
    let mut w = ObservationWriter::create(path, columns).unwrap();
    let mut image = 0;
    let mut written = 0;
    while written < rows {
        let q: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
        let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        let q = q.map(|v| v / n);
        let vel = velocity.then(|| std::array::from_fn(|_| rng.gen_range(-40.0..40.0)));
        for _ in 0..5.min(rows - written) {
            w.write_row(&ObsRow {
                image,
                q,
                s: rng.gen_range(0.0..511.0),
                l: rng.gen_range(0.0..511.0),
                ra_deg: rng.gen_range(0.0..360.0),
                dec_deg: rng.gen_range(-90.0..90.0),
                velocity_kms: vel,
                star_id: Some(rng.gen_range(0..2_500_000)),
                mag: Some(rng.gen_range(-1.0..12.0)),
                centroid_sigma_px: None,
                t: None,
                temp_c: None,
            })
            .unwrap();
            written += 1;
        }
        image += 1;
    }
    w.commit().unwrap();
}

fn bench(c: &mut Criterion) {
    let rows: usize = std::env::var("NAVCAL_BENCH_ROWS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1_000_000);
    let dir = tempfile::tempdir().unwrap();
    for velocity in [false, true] {
        let path = dir.path().join(format!("obs_{velocity}.csv"));
        generate(&path, rows, velocity);
        let bytes = std::fs::metadata(&path).unwrap().len();
        let mut file = ObservationFile::open(&path, paper_detector()).unwrap();
        let stats = file.scan().unwrap();
        assert_eq!(stats.rows, rows as u64);
        eprintln!(
            "file: {rows} rows, {:.1} MB, {:.1} bytes/row, velocity columns: {velocity}",
            bytes as f64 / 1e6,
            bytes as f64 / rows as f64
        );
        let name = if velocity { "with_velocity" } else { "plain" };
        let pass = |file: &mut ObservationFile| {
            let mut n = 0usize;
            file.pass(&mut |chunk| {
                n += chunk.len();
                Ok(())
            })
            .unwrap();
            assert_eq!(n, rows);
        };
        let mut g = c.benchmark_group(format!("csv_pass_{name}"));
        g.sample_size(10);
        g.throughput(Throughput::Bytes(bytes));
        g.bench_function("bytes", |b| b.iter(|| pass(&mut file)));
        g.throughput(Throughput::Elements(rows as u64));
        g.bench_function("rows", |b| b.iter(|| pass(&mut file)));
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);

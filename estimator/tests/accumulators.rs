//! Accumulators (docs/spec.md §5): merge over a split equals one pass, the shared-block path equals
//! the general path, checkpoints restore bit for bit, parallel folding equals sequential.
#![allow(clippy::needless_range_loop)] // index loops read as the formulas they check

mod common;

use common::*;
use navcal_estimator::{
    AttitudeProfile, EstimationError, Linearization, NormalEquations, ParallelSliceLinearization,
    Parameter, SharedBlockNormals, SliceSource, StreamingLinearization,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn assert_normals_close(a: &NormalEquations, b: &NormalEquations, tol: f64) {
    assert_eq!(a.dim(), b.dim());
    let n = a.dim();
    let scale = (0..n).map(|i| b.get(i, i).abs()).fold(0.0, f64::max);
    for i in 0..n {
        for j in 0..n {
            let d = (a.get(i, j) - b.get(i, j)).abs();
            assert!(
                d <= tol * scale,
                "N[{i},{j}]: {} vs {}",
                a.get(i, j),
                b.get(i, j)
            );
        }
    }
    let bs = b.rhs().iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(
        max_rel(a.rhs(), b.rhs(), bs) <= tol,
        "rhs {:?} vs {:?}",
        a.rhs(),
        b.rhs()
    );
    assert!(
        (a.rtr() - b.rtr()).abs() <= tol * b.rtr().abs(),
        "rtr {} vs {}",
        a.rtr(),
        b.rtr()
    );
    assert_eq!(a.rows(), b.rows());
    assert_eq!(a.observations(), b.observations());
}

fn random_rows(n: usize, count: usize, seed: u64) -> Vec<(Vec<f64>, f64, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let j: Vec<f64> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
            (j, rng.gen_range(-1.0..1.0), rng.gen_range(0.5..2.0))
        })
        .collect()
}

#[test]
fn merge_of_split_equals_one_accumulator() {
    let rows = random_rows(7, 5000, 1);
    let mut whole = NormalEquations::new(7);
    for (j, r, w) in &rows {
        whole.add_row(j, *r, *w);
        whole.count_observation();
    }
    for cut in [1, 1234, 2500, 4999] {
        let mut a = NormalEquations::new(7);
        let mut b = NormalEquations::new(7);
        for (i, (j, r, w)) in rows.iter().enumerate() {
            let acc = if i < cut { &mut a } else { &mut b };
            acc.add_row(j, *r, *w);
            acc.count_observation();
        }
        a.merge(&b).unwrap();
        assert_normals_close(&a, &whole, 1e-12);
    }
    // Mismatched sizes are an error, not a panic.
    assert!(matches!(
        whole.merge(&NormalEquations::new(3)),
        Err(EstimationError::InvalidInput(_))
    ));
}

#[test]
fn merge_of_linearization_passes_over_a_split() {
    let p = DecayFit::new();
    let data = DecayFit::data(&[2.0, 0.7, 0.5], 3001, 0.01, 2);
    let x = [1.8, 0.8, 0.4];
    let free = [0, 1, 2];
    let whole = StreamingLinearization::new(&p, SliceSource::new(&data))
        .normals(&x, &free)
        .unwrap();
    let (l, r) = data.split_at(1000);
    let mut a = StreamingLinearization::new(&p, SliceSource::new(l))
        .normals(&x, &free)
        .unwrap();
    let b = StreamingLinearization::new(&p, SliceSource::new(r))
        .normals(&x, &free)
        .unwrap();
    a.merge(&b).unwrap();
    assert_normals_close(&a, &whole, 1e-12);
}

fn monomials(x: f64, y: f64) -> [f64; 10] {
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
    ]
}

#[test]
fn shared_block_equals_general_path() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let mut block = SharedBlockNormals::new(10, 2);
    let mut general = NormalEquations::new(20);
    let mut generic = SharedBlockNormals::new(7, 3); // exercises the non-specialised fold
    let mut general7 = NormalEquations::new(21);
    for _ in 0..20000 {
        let (x, y) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let m = monomials(x, y);
        let r = [rng.gen_range(-1e-3..1e-3), rng.gen_range(-1e-3..1e-3)];
        let w = rng.gen_range(0.5..1.5);
        block.add(&m, &r, w);
        for k in 0..2 {
            let mut j = [0.0; 20];
            j[k * 10..k * 10 + 10].copy_from_slice(&m);
            general.add_row(&j, r[k], w);
        }
        general.count_observation();

        let m7 = &m[..7];
        let r3 = [r[0], r[1], rng.gen_range(-1.0..1.0)];
        generic.add(m7, &r3, w);
        for k in 0..3 {
            let mut j = [0.0; 21];
            j[k * 7..k * 7 + 7].copy_from_slice(m7);
            general7.add_row(&j, r3[k], w);
        }
        general7.count_observation();
    }
    assert_normals_close(&block.to_normal_equations(), &general, 1e-12);
    assert_normals_close(&generic.to_normal_equations(), &general7, 1e-12);

    let params: Vec<Parameter> = (0..20)
        .map(|i| Parameter::new(format!("c{i}"), "1", 1.0, "poly"))
        .collect();
    let s_block = block.step(&params).unwrap();
    let s_general = general.step(0.0, &params).unwrap();
    let scale = s_general.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(
        max_rel(&s_block, &s_general, scale) < 1e-12,
        "{s_block:?}\n{s_general:?}"
    );

    // Shifting the coefficients of a linear problem equals re-folding at the new ones.
    let delta: Vec<f64> = (0..20).map(|i| 1e-4 * (i as f64 - 9.5)).collect();
    let shifted = block.shifted(&delta).unwrap();
    let mut refold = SharedBlockNormals::new(10, 2);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..20000 {
        let (x, y) = (rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let m = monomials(x, y);
        let mut r = [rng.gen_range(-1e-3..1e-3), rng.gen_range(-1e-3..1e-3)];
        let w = rng.gen_range(0.5..1.5);
        for k in 0..2 {
            r[k] += (0..10).map(|a| m[a] * delta[k * 10 + a]).sum::<f64>();
        }
        refold.add(&m, &r, w);
        // keep the generator in step with the first loop
        let _ = rng.gen_range(-1.0..1.0);
    }
    assert_normals_close(
        &shifted.to_normal_equations(),
        &refold.to_normal_equations(),
        1e-9,
    );

    // A singular block is an error carrying diagnostics.
    let mut flat = SharedBlockNormals::new(10, 2);
    for i in 0..100 {
        let m = monomials(i as f64 / 100.0, 0.0); // y = 0: the y monomials never vary
        flat.add(&m, &[0.1, 0.2], 1.0);
    }
    match flat.step(&params) {
        Err(EstimationError::Singular(s)) => assert!(s.diagnostics.scaled_condition_number > 1e14),
        other => panic!("expected Singular, got {other:?}"),
    }
    assert!(block.merge(&SharedBlockNormals::new(10, 1)).is_err());
}

#[test]
fn shared_block_merge_equals_one_accumulator() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let obs: Vec<([f64; 10], [f64; 2])> = (0..10000)
        .map(|_| {
            let m = monomials(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
            (m, [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)])
        })
        .collect();
    let mut whole = SharedBlockNormals::new(10, 2);
    obs.iter().for_each(|(m, r)| whole.add(m, r, 1.0));
    let mut a = SharedBlockNormals::new(10, 2);
    let mut b = SharedBlockNormals::new(10, 2);
    for (i, (m, r)) in obs.iter().enumerate() {
        if i % 3 == 0 { &mut a } else { &mut b }.add(m, r, 1.0);
    }
    a.merge(&b).unwrap();
    assert_normals_close(
        &a.to_normal_equations(),
        &whole.to_normal_equations(),
        1e-12,
    );
}

#[test]
fn checkpoint_mid_stream_restores_bit_for_bit() {
    let rows = random_rows(5, 4000, 5);
    let mut straight = NormalEquations::new(5);
    let mut first = NormalEquations::new(5);
    for (i, (j, r, w)) in rows.iter().enumerate() {
        straight.add_row(j, *r, *w);
        if i < 1777 {
            first.add_row(j, *r, *w);
        }
    }
    let saved = serde_json::to_string(&first).unwrap();
    let mut resumed: NormalEquations = serde_json::from_str(&saved).unwrap();
    assert_eq!(resumed, first);
    for (j, r, w) in &rows[1777..] {
        resumed.add_row(j, *r, *w);
    }
    assert_eq!(resumed, straight, "resumed accumulator differs");
    let params: Vec<Parameter> = (0..5)
        .map(|i| Parameter::new(format!("p{i}"), "1", 1.0, "g"))
        .collect();
    assert_eq!(
        resumed.step(0.0, &params).unwrap(),
        straight.step(0.0, &params).unwrap()
    );

    // Shared block and attitude profile likewise.
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    type Sample = ([f64; 10], [f64; 2], [f64; 3], [f64; 3]);
    let obs: Vec<Sample> = (0..3000)
        .map(|_| {
            let v =
                |rng: &mut ChaCha8Rng| [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0), 1.0];
            (
                monomials(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)),
                [rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)],
                v(&mut rng),
                v(&mut rng),
            )
        })
        .collect();
    let mut block = SharedBlockNormals::new(10, 2);
    let mut att = AttitudeProfile::new();
    let mut block_straight = SharedBlockNormals::new(10, 2);
    let mut att_straight = AttitudeProfile::new();
    for (i, (m, r, a, b)) in obs.iter().enumerate() {
        block_straight.add(m, r, 1.0);
        att_straight.add(*a, *b, 1.0);
        if i == 1000 {
            block = serde_json::from_str(&serde_json::to_string(&block).unwrap()).unwrap();
            att = serde_json::from_str(&serde_json::to_string(&att).unwrap()).unwrap();
        }
        block.add(m, r, 1.0);
        att.add(*a, *b, 1.0);
    }
    assert_eq!(block, block_straight);
    assert_eq!(att, att_straight);

    // A damaged checkpoint is an error, not a panic later.
    let bad = r#"{"m":10,"k":2,"block":[1.0],"rhs":[],"rtr":0.0,"observations":0,"rows":0}"#;
    let err = serde_json::from_str::<SharedBlockNormals>(bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("need 55 block"), "{err}");
    let bad = r#"{"n":3,"ata":[1.0],"atb":[0.0,0.0,0.0],"rtr":0.0,"observations":0,"rows":0}"#;
    let err = serde_json::from_str::<NormalEquations>(bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("9 matrix entries"), "{err}");
}

#[test]
fn parallel_fold_equals_sequential() {
    let p = DecayFit::new();
    let data = DecayFit::data(&[2.0, 0.7, 0.5], 20001, 0.01, 7);
    let x = [1.9, 0.75, 0.45];
    let free = [0, 2];
    let seq = StreamingLinearization::new(&p, SliceSource::new(&data))
        .normals(&x, &free)
        .unwrap();
    let mut par = ParallelSliceLinearization::new(&p, &data, 2).unwrap();
    assert_eq!(par.threads(), 2);
    let n = par.normals(&x, &free).unwrap();
    assert_normals_close(&n, &seq, 1e-12);
    let c = par.cost(&x).unwrap();
    assert!((c - seq.rtr()).abs() <= 1e-12 * seq.rtr());
    // Reproducible: the cut does not depend on scheduling.
    assert_eq!(par.normals(&x, &free).unwrap(), n);

    // With per-group local parameters the cuts fall on group boundaries.
    let g = GroupedDecay::new(4.0);
    let gdata = GroupedDecay::data(&[2.0, 0.7], 37, 50, 0.01, 8);
    let xs = [1.9, 0.72];
    let seq = StreamingLinearization::new(&g, SliceSource::new(&gdata))
        .with_local(&g)
        .normals(&xs, &[0, 1])
        .unwrap();
    let mut par = ParallelSliceLinearization::new(&g, &gdata, 2)
        .unwrap()
        .with_local(&g)
        .with_parts(7);
    assert_normals_close(&par.normals(&xs, &[0, 1]).unwrap(), &seq, 1e-12);
}

//! The per-star folds of each step into the stage's normal equations: the external fold of
//! navcal-models' `external_fast`, the general fold with the per-image Schur group, and the
//! internal shared block (docs/onboard.md; the host's `problems::{external_fast,
//! internal_fast}`).

use super::*;

impl<const NT: usize, const N2: usize, const NE: usize> Calibrator<NT, N2, NE> {
    /// The external fold of navcal-models' `external_fast`: both rows of a star summed
    /// before they are added, as the host's fold does.
    pub(super) fn fold_external_fast(&mut self, u: &Vec3, v: &Vec3, r: &[f64; 2], iw: f64) {
        let iz = 1.0 / u[2];
        let mut j0 = [0.0; NE];
        let mut j1 = [0.0; NE];
        for ((j0c, j1c), da) in j0.iter_mut().zip(j1.iter_mut()).zip(self.frame.da.iter()) {
            let du = apply(da, v);
            *j0c = -(du[0] - u[0] * iz * du[2]) * iz * iw;
            *j1c = -(du[1] - u[1] * iz * du[2]) * iz * iw;
        }
        let n = &mut self.ne;
        for (a, (row, ba)) in n.ata.iter_mut().zip(n.atb.iter_mut()).enumerate() {
            let (ja0, ja1) = (j0.get(a).copied(), j1.get(a).copied());
            let (ja0, ja1) = (ja0.unwrap_or(f64::NAN), ja1.unwrap_or(f64::NAN));
            for ((dst, jb0), jb1) in row.iter_mut().zip(j0.iter()).zip(j1.iter()).skip(a) {
                *dst += ja0 * jb0 + ja1 * jb1;
            }
            *ba += ja0 * r[0] + ja1 * r[1];
        }
        n.rtr += r[0] * r[0] + r[1] * r[1];
        n.rows = n.rows.saturating_add(2);
        n.observations = n.observations.saturating_add(1);
    }

    /// The general external fold (attitude term or harmonics): each row added on its own,
    /// the harmonic columns the angle's column times the basis value.
    pub(super) fn fold_external(
        &mut self,
        image: u64,
        u: &Vec3,
        w: &Vec3,
        r: &[f64; 2],
        jl: Option<&[[f64; 3]; 2]>,
        iw: f64,
    ) {
        let iz = 1.0 / u[2];
        let mut jx = [0.0; NE];
        let mut jy = [0.0; NE];
        let nh = 2 * Self::HARMONICS;
        for (c, d) in self.frame.d.iter().enumerate() {
            let du = apply(d, w);
            let (gx, gy) = (
                -(du[0] - u[0] * iz * du[2]) * iz * iw,
                -(du[1] - u[1] * iz * du[2]) * iz * iw,
            );
            if let (Some(x), Some(y)) = (jx.get_mut(c), jy.get_mut(c)) {
                (*x, *y) = (gx, gy);
            }
            for (k, b) in self.frame.basis.iter().take(nh).enumerate() {
                let i = 3 + c * nh + k;
                if let (Some(x), Some(y)) = (jx.get_mut(i), jy.get_mut(i)) {
                    (*x, *y) = (gx * b, gy * b);
                }
            }
        }
        fold_rows(
            &mut self.ne,
            &mut self.ge,
            prior_information(&self.cfg),
            image,
            [&jx, &jy],
            r,
            jl,
        );
    }

    /// The general internal fold: `∂r/∂a = −m/σ` on its axis's block.
    pub(super) fn fold_internal(
        &mut self,
        image: u64,
        mono: &[f64; NT],
        r: &[f64; 2],
        jl: Option<&[[f64; 3]; 2]>,
        iw: f64,
    ) {
        let mut jx = [0.0; N2];
        let mut jy = [0.0; N2];
        for (i, m) in mono.iter().enumerate() {
            if let Some(x) = jx.get_mut(i) {
                *x = -m * iw;
            }
            if let Some(y) = jy.get_mut(i + NT) {
                *y = -m * iw;
            }
        }
        fold_rows(
            &mut self.ni,
            &mut self.gi,
            prior_information(&self.cfg),
            image,
            [&jx, &jy],
            r,
            jl,
        );
    }

    /// The shared block of `internal_fast`: residuals about the pass's coefficients,
    /// weight `1/σ²`.
    pub(super) fn fold_block(&mut self, mono: &[f64; NT], r: [f64; 2]) {
        let w = self.weights[1];
        let b = &mut self.block;
        // Row `a` from column `a` rounded down to even, so the updates are whole pairs
        // (they vectorise); the entries left of the diagonal are scratch, never read, and
        // each upper entry is the host's `(w m_a) m_b` sum.
        for (a, (row, ma)) in b.g.iter_mut().zip(mono.iter()).enumerate() {
            let wa = w * ma;
            let from = a & !1;
            if let (Some(dst), Some(src)) = (row.get_mut(from..), mono.get(from..)) {
                for (d, mb) in dst.iter_mut().zip(src.iter()) {
                    *d += wa * mb;
                }
            }
        }
        let mut s = 0.0;
        for (ck, rk) in b.c.iter_mut().zip(r.iter()) {
            let wr = w * rk;
            for (dst, m) in ck.iter_mut().zip(mono.iter()) {
                *dst += wr * m;
            }
            s += rk * rk;
        }
        b.rtr += w * s;
        b.observations = b.observations.saturating_add(1);
    }
}

/// Fold a star's two rows into `acc`, through its image's Schur group with the attitude
/// term (a new image eliminates the previous one first).
pub(super) fn fold_rows<const N: usize>(
    acc: &mut Normals<N>,
    group: &mut Group<N>,
    prior: f64,
    image: u64,
    j: [&[f64; N]; 2],
    r: &[f64; 2],
    jl: Option<&[[f64; 3]; 2]>,
) {
    match jl {
        Some(jl) => {
            if group.key != Some(image) {
                group.flush(acc, prior);
                group.key = Some(image);
            }
            group.add_row(acc, j[0], &jl[0], r[0]);
            group.add_row(acc, j[1], &jl[1], r[1]);
        }
        None => {
            acc.add_row(j[0], r[0], 1.0);
            acc.add_row(j[1], r[1], 1.0);
        }
    }
    acc.observations = acc.observations.saturating_add(1);
}

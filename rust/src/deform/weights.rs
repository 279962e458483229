//! Based on: SPEC §0/§7 (the control layer may use other deformers): skinning weights
//! for linear-blend and dual-quaternion skinning, as given (a rigged glTF, a MakeHuman
//! `.mhw`) or derived automatically from the point-to-line binding (beyond the paper).
//!
//! Automatic weights: a vertex attached to segment `p → c` (rigid with joint `p`'s
//! transform) with parameter `α` blends with the joint across each plane:
//! `w_pp = ½ σ((α − ½)/½)` towards `p`'s parent at the proximal plane (none when `p` is
//! the root) and `w_c = ½ σ((½ − α)/½)` towards `c` at the distal plane (`σ` the
//! smoothstep on `[0, 1]`), `w_p = 1 − w_pp − w_c`. On a plane both neighbouring
//! segments give ½/½, so the weights are continuous across it.

use crate::error::{Error, Result};
use crate::mapping::SkeletonBinding;

/// Sparse per-vertex joint weights (each vertex's weights are ≥ 0 and sum to 1).
#[derive(Debug, Clone, PartialEq)]
pub struct SkinWeights {
    n_joints: usize,
    offsets: Vec<u32>,
    joints: Vec<u32>,
    weights: Vec<f64>,
    report: WeightsReport,
}

/// What [`SkinWeights`] construction did.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct WeightsReport {
    /// vertices
    pub vertices: usize,
    /// vertices that had no positive weight: bound rigidly to the root (counted fallback)
    pub unweighted: usize,
    /// largest number of influences of a vertex
    pub max_influences: usize,
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl SkinWeights {
    /// From rows of `k` influences per vertex (the glTF `JOINTS_0`/`WEIGHTS_0` layout):
    /// `joints`, `weights`: #V·k values, row-major. Zero weights are padding. Weights
    /// must be finite and ≥ 0 and joint indices < `n_joints` (errors name the row); each
    /// row is normalised to sum 1; a row without positive weight is bound to `root`
    /// and counted in [`WeightsReport::unweighted`].
    pub fn from_rows(
        n_joints: usize,
        root: usize,
        k: usize,
        joints: &[u32],
        weights: &[f64],
    ) -> Result<SkinWeights> {
        if k == 0 || joints.len() != weights.len() || joints.len() % k != 0 {
            return Err(Error::Shape {
                what: "skin weights".into(),
                expected: format!("joints and weights of equal shape (n, k), k ≥ 1 (k = {k})"),
                got: format!("{} joint and {} weight values", joints.len(), weights.len()),
            });
        }
        let n = joints.len() / k;
        let mut rows = Vec::with_capacity(n);
        for v in 0..n {
            let mut row = Vec::with_capacity(k);
            for i in v * k..(v + 1) * k {
                let (j, w) = (joints[i], weights[i]);
                if !w.is_finite() || w < 0.0 {
                    return Err(Error::invalid(format!(
                        "weights[{v}] holds {w}; weights must be finite and ≥ 0"
                    )));
                }
                if w > 0.0 {
                    if j as usize >= n_joints {
                        return Err(Error::IndexOutOfRange {
                            what: "joints".into(),
                            row: v,
                            index: j as u64,
                            len: n_joints,
                        });
                    }
                    row.push((j, w));
                }
            }
            rows.push(row);
        }
        Ok(Self::from_lists(n_joints, root, rows))
    }

    /// From per-vertex lists of `(joint, weight)` (trusted: joints < `n_joints`,
    /// weights finite ≥ 0). Duplicate joints are merged; rows normalised.
    fn from_lists(n_joints: usize, root: usize, rows: Vec<Vec<(u32, f64)>>) -> SkinWeights {
        let mut offsets = Vec::with_capacity(rows.len() + 1);
        let mut joints = Vec::new();
        let mut weights = Vec::new();
        let mut report = WeightsReport {
            vertices: rows.len(),
            ..Default::default()
        };
        offsets.push(0);
        for mut row in rows {
            row.sort_by_key(|e| e.0);
            let mut merged: Vec<(u32, f64)> = Vec::with_capacity(row.len());
            for (j, w) in row {
                match merged.last_mut() {
                    Some(last) if last.0 == j => last.1 += w,
                    _ => merged.push((j, w)),
                }
            }
            merged.retain(|e| e.1 > 0.0);
            let sum: f64 = merged.iter().map(|e| e.1).sum();
            if merged.is_empty() || sum <= 0.0 {
                report.unweighted += 1;
                merged = vec![(root as u32, 1.0)];
            } else {
                for e in &mut merged {
                    e.1 /= sum;
                }
            }
            report.max_influences = report.max_influences.max(merged.len());
            for (j, w) in merged {
                joints.push(j);
                weights.push(w);
            }
            offsets.push(joints.len() as u32);
        }
        SkinWeights {
            n_joints,
            offsets,
            joints,
            weights,
            report,
        }
    }

    /// Automatic weights from a point-to-line binding (see the module docs).
    pub fn from_binding(binding: &SkeletonBinding) -> SkinWeights {
        let s = binding.skeleton();
        let rows = (0..binding.len())
            .map(|v| {
                let mut row = Vec::with_capacity(4);
                for t in binding.terms_of(v) {
                    let pair = &binding.pairs()[t.pair as usize];
                    let (p, c) = (pair.parent, pair.segment);
                    let w_pp = match s.parent(p) {
                        Some(_) => 0.5 * smoothstep((t.alpha - 0.5) / 0.5),
                        None => 0.0,
                    };
                    let w_c = 0.5 * smoothstep((0.5 - t.alpha) / 0.5);
                    if let Some(pp) = s.parent(p) {
                        row.push((pp as u32, t.weight * w_pp));
                    }
                    row.push((c as u32, t.weight * w_c));
                    row.push((p as u32, t.weight * (1.0 - w_pp - w_c)));
                }
                row
            })
            .collect();
        Self::from_lists(s.len(), s.root(), rows)
    }

    /// Number of vertices #V.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// True for no vertices.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of joints the indices refer to.
    pub fn n_joints(&self) -> usize {
        self.n_joints
    }

    /// The influences of vertex `v`: (joint indices, weights summing to 1).
    pub fn of(&self, v: usize) -> (&[u32], &[f64]) {
        let r = self.offsets[v] as usize..self.offsets[v + 1] as usize;
        (&self.joints[r.clone()], &self.weights[r])
    }

    /// What construction did.
    pub fn report(&self) -> &WeightsReport {
        &self.report
    }

    /// Dense rows: #V×`k` joints and weights with `k` = the largest influence count
    /// (zero-weight padding with joint 0).
    pub fn to_rows(&self) -> (usize, Vec<u32>, Vec<f64>) {
        let k = self.report.max_influences.max(1);
        let mut j = vec![0u32; self.len() * k];
        let mut w = vec![0.0; self.len() * k];
        for v in 0..self.len() {
            let (jj, ww) = self.of(v);
            j[v * k..v * k + jj.len()].copy_from_slice(jj);
            w[v * k..v * k + ww.len()].copy_from_slice(ww);
        }
        (k, j, w)
    }
}

#[cfg(test)]
mod tests {
    use super::super::testkit::*;
    use super::*;

    #[test]
    fn rows_are_validated_and_normalised() {
        let w = SkinWeights::from_rows(
            3,
            0,
            2,
            &[1, 2, 0, 0, 2, 2],
            &[1.0, 3.0, 0.0, 0.0, 1.0, 1.0],
        )
        .unwrap();
        assert_eq!(w.of(0), (&[1u32, 2][..], &[0.25, 0.75][..]));
        assert_eq!(w.of(1), (&[0u32][..], &[1.0][..]));
        assert_eq!(w.of(2), (&[2u32][..], &[1.0][..]));
        assert_eq!(w.report().unweighted, 1);
        assert!(SkinWeights::from_rows(3, 0, 2, &[5, 0], &[1.0, 0.0]).is_err());
        assert!(SkinWeights::from_rows(3, 0, 2, &[1, 0], &[f64::NAN, 0.0]).is_err());
        assert!(SkinWeights::from_rows(3, 0, 2, &[1, 0], &[-1.0, 0.0]).is_err());
        assert!(SkinWeights::from_rows(3, 0, 2, &[1, 0, 1], &[1.0, 0.0, 1.0]).is_err());
    }

    #[test]
    fn automatic_weights_are_continuous_across_the_plane() {
        let (mesh, s) = cylinder_chain();
        let b = SkeletonBinding::bind(&mesh, &s, &[]).unwrap();
        let w = SkinWeights::from_binding(&b);
        // the ring at the joint: ½ joint 0 and ½ joint 1 whichever side it is on
        for v in (ALONG / 2) * AROUND..(ALONG / 2 + 1) * AROUND {
            let (j, ww) = w.of(v);
            assert_eq!(j, &[0, 1]);
            assert!((ww[0] - 0.5).abs() < 1e-9 && (ww[1] - 0.5).abs() < 1e-9);
        }
        // mid-segment rings follow their segment's joint only
        let (j, _) = w.of((ALONG / 4) * AROUND);
        assert_eq!(j, &[0]);
        let (j, _) = w.of((3 * ALONG / 4) * AROUND);
        assert_eq!(j, &[1]);
        for v in 0..w.len() {
            let s: f64 = w.of(v).1.iter().sum();
            assert!((s - 1.0).abs() < 1e-12);
        }
    }
}

//! Based on: SPEC §5 (a skeleton is a hierarchy of joints: name, parent, rest offset,
//! rest rotation), validated once at construction.

use crate::error::{Error, Result};

/// Quaternions whose norm is further than this from 1 are rejected (closer ones are
/// normalised): catches rows that are not rotations (e.g. Euler angles by mistake).
pub(crate) const UNIT_TOLERANCE: f64 = 1e-3;

/// A joint hierarchy with its rest pose (immutable, validated).
///
/// Joint `i` has a name (unique, non-empty), a parent (`None` for the one root), a rest
/// offset (its position in the parent's frame, in the parent's units) and a rest
/// rotation (unit quaternion `[x, y, z, w]`, the joint's local rotation at rest).
/// Parents need not come before children; [`Skeleton::order`] gives a parents-first
/// order (depth-first from the root, children in index order — the identity for BVH
/// and for any skeleton with `parents[i] < i`).
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    rest_offsets: Vec<[f64; 3]>,
    rest_rotations: Vec<[f64; 4]>,
    children: Vec<Vec<usize>>,
    order: Vec<usize>,
    root: usize,
}

/// Normalise a quaternion row, rejecting non-finite and non-unit rows.
pub(crate) fn unit_quat(q: [f64; 4], what: &str, row: usize) -> Result<[f64; 4]> {
    if q.iter().any(|v| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: what.into(),
            row,
        });
    }
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if (n - 1.0).abs() > UNIT_TOLERANCE {
        return Err(Error::invalid(format!(
            "{what}[{row}] = {q:?} is not a unit quaternion [x, y, z, w] (norm {n:.6}); \
             rotations must be unit quaternions in x, y, z, w order"
        )));
    }
    Ok([q[0] / n, q[1] / n, q[2] / n, q[3] / n])
}

/// Reject non-finite rows.
pub(crate) fn finite3(v: [f64; 3], what: &str, row: usize) -> Result<[f64; 3]> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: what.into(),
            row,
        });
    }
    Ok(v)
}

impl Skeleton {
    /// Build and validate a skeleton.
    ///
    /// - `names`: #J unique, non-empty joint names
    /// - `parents`: #J, `None` for the root (exactly one), else the parent's index; the
    ///   hierarchy must be acyclic (a cycle is reported with the joints on it)
    /// - `rest_offsets`: #J×3, joint position in its parent's frame (the root's offset is
    ///   its rest position in the world)
    /// - `rest_rotations`: #J×4 unit quaternions `[x, y, z, w]` (normalised when within
    ///   1e-3 of unit norm), or `None` for identities
    pub fn new(
        names: Vec<String>,
        parents: Vec<Option<usize>>,
        rest_offsets: Vec<[f64; 3]>,
        rest_rotations: Option<Vec<[f64; 4]>>,
    ) -> Result<Skeleton> {
        let n = names.len();
        if n == 0 {
            return Err(Error::Empty {
                what: "skeleton (no joints)".into(),
            });
        }
        let shape = |what: &str, k: usize, got: usize| Error::Shape {
            what: what.into(),
            expected: format!("{n} rows (one per joint name), {k} values each"),
            got: format!("{got} rows"),
        };
        if parents.len() != n {
            return Err(shape("parents", 1, parents.len()));
        }
        if rest_offsets.len() != n {
            return Err(shape("rest_offsets", 3, rest_offsets.len()));
        }
        let rest_rotations = rest_rotations.unwrap_or_else(|| vec![[0.0, 0.0, 0.0, 1.0]; n]);
        if rest_rotations.len() != n {
            return Err(shape("rest_rotations", 4, rest_rotations.len()));
        }
        let mut seen = std::collections::HashMap::with_capacity(n);
        for (i, name) in names.iter().enumerate() {
            if name.is_empty() {
                return Err(Error::invalid(format!("names[{i}] is empty")));
            }
            if let Some(j) = seen.insert(name.as_str(), i) {
                return Err(Error::invalid(format!(
                    "joint name '{name}' is used twice (joints {j} and {i}); names must be unique"
                )));
            }
        }
        let rest_offsets = rest_offsets
            .into_iter()
            .enumerate()
            .map(|(i, v)| finite3(v, "rest_offsets", i))
            .collect::<Result<Vec<_>>>()?;
        let rest_rotations = rest_rotations
            .into_iter()
            .enumerate()
            .map(|(i, q)| unit_quat(q, "rest_rotations", i))
            .collect::<Result<Vec<_>>>()?;

        let mut root = None;
        let mut children = vec![Vec::new(); n];
        for (i, p) in parents.iter().enumerate() {
            match *p {
                None => {
                    if let Some(r) = root {
                        return Err(Error::invalid(format!(
                            "skeleton has several roots ('{}' = joint {r} and '{}' = joint {i}); \
                             exactly one joint may have no parent (add a common root)",
                            names[r], names[i]
                        )));
                    }
                    root = Some(i);
                }
                Some(p) if p >= n => {
                    return Err(Error::IndexOutOfRange {
                        what: "parents".into(),
                        row: i,
                        index: p as u64,
                        len: n,
                    })
                }
                Some(p) if p == i => {
                    return Err(Error::invalid(format!(
                        "joint {i} '{}' is its own parent (a cycle in parents)",
                        names[i]
                    )))
                }
                Some(p) => children[p].push(i),
            }
        }
        let Some(root) = root else {
            return Err(cycle_error(&names, &parents, 0));
        };
        // Depth-first preorder from the root, children in index order.
        let mut order = Vec::with_capacity(n);
        let mut stack = vec![root];
        while let Some(j) = stack.pop() {
            order.push(j);
            stack.extend(children[j].iter().rev());
        }
        if order.len() != n {
            let mut reached = vec![false; n];
            for &j in &order {
                reached[j] = true;
            }
            let first = (0..n).find(|&j| !reached[j]).unwrap_or(0);
            return Err(cycle_error(&names, &parents, first));
        }
        Ok(Skeleton {
            names,
            parents,
            rest_offsets,
            rest_rotations,
            children,
            order,
            root,
        })
    }

    /// Number of joints #J.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Always false (a skeleton has at least one joint); for clippy's `len` rule.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Joint names, #J.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Index of the joint called `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Parents, #J (`None` for the root).
    pub fn parents(&self) -> &[Option<usize>] {
        &self.parents
    }

    /// Parent of joint `i`.
    pub fn parent(&self, i: usize) -> Option<usize> {
        self.parents[i]
    }

    /// Children of joint `i`, in index order.
    pub fn children(&self, i: usize) -> &[usize] {
        &self.children[i]
    }

    /// The root joint.
    pub fn root(&self) -> usize {
        self.root
    }

    /// Parents-first order of all joints (#J): depth-first from the root, children in
    /// index order.
    pub fn order(&self) -> &[usize] {
        &self.order
    }

    /// Rest offsets, #J×3 (position in the parent's frame).
    pub fn rest_offsets(&self) -> &[[f64; 3]] {
        &self.rest_offsets
    }

    /// Rest local rotations, #J×4 unit quaternions `[x, y, z, w]`.
    pub fn rest_rotations(&self) -> &[[f64; 4]] {
        &self.rest_rotations
    }

    /// Segments (parent, child), one per non-root joint, in child index order.
    pub fn segments(&self) -> Vec<(usize, usize)> {
        (0..self.len())
            .filter_map(|c| self.parents[c].map(|p| (p, c)))
            .collect()
    }

    /// Depth of each joint (root 0), #J.
    pub fn depths(&self) -> Vec<usize> {
        let mut d = vec![0; self.len()];
        for &j in &self.order {
            if let Some(p) = self.parents[j] {
                d[j] = d[p] + 1;
            }
        }
        d
    }

    /// Same hierarchy with different rest offsets/rotations (validated like `new`).
    pub fn with_rest(
        &self,
        rest_offsets: Vec<[f64; 3]>,
        rest_rotations: Option<Vec<[f64; 4]>>,
    ) -> Result<Skeleton> {
        Skeleton::new(
            self.names.clone(),
            self.parents.clone(),
            rest_offsets,
            rest_rotations.or_else(|| Some(self.rest_rotations.clone())),
        )
    }
}

fn cycle_error(names: &[String], parents: &[Option<usize>], start: usize) -> Error {
    // Walk up from `start` until a joint repeats: the repeated part is the cycle.
    let n = names.len();
    let mut pos = vec![usize::MAX; n];
    let mut path = Vec::new();
    let mut j = start;
    loop {
        if pos[j] != usize::MAX {
            let cyc: Vec<String> = path[pos[j]..]
                .iter()
                .map(|&k: &usize| format!("{k} '{}'", names[k]))
                .collect();
            return Error::invalid(format!(
                "parents contain a cycle: {} -> back to {}",
                cyc.join(" -> "),
                cyc[0]
            ));
        }
        pos[j] = path.len();
        path.push(j);
        match parents[j] {
            Some(p) if p < n => j = p,
            _ => {
                return Error::invalid(format!(
                    "parents: joint {start} '{}' is not connected to a root",
                    names[start]
                ))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (0..n).map(|i| format!("j{i}")).collect()
    }

    #[test]
    fn order_is_parents_first_for_any_index_order() {
        // 2 is the root, 0 child of 2, 1 child of 0, 3 child of 2
        let s = Skeleton::new(
            names(4),
            vec![Some(2), Some(0), None, Some(2)],
            vec![[0.0; 3]; 4],
            None,
        )
        .unwrap();
        assert_eq!(s.root(), 2);
        assert_eq!(s.order(), &[2, 0, 1, 3]);
        assert_eq!(s.children(2), &[0, 3]);
        assert_eq!(s.depths(), vec![1, 2, 0, 1]);
    }

    #[test]
    fn rejects_cycles_and_bad_parents_with_names() {
        let e = Skeleton::new(
            names(4),
            vec![None, Some(3), Some(1), Some(2)],
            vec![[0.0; 3]; 4],
            None,
        )
        .unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("cycle") && m.contains("'j1'") && m.contains("'j3'"),
            "{m}"
        );
        let e =
            Skeleton::new(names(2), vec![Some(1), Some(0)], vec![[0.0; 3]; 2], None).unwrap_err();
        assert!(e.to_string().contains("cycle"), "{e}");
        let e = Skeleton::new(names(2), vec![None, Some(1)], vec![[0.0; 3]; 2], None).unwrap_err();
        assert!(e.to_string().contains("own parent"), "{e}");
        let e = Skeleton::new(names(2), vec![None, Some(7)], vec![[0.0; 3]; 2], None).unwrap_err();
        assert!(matches!(
            e,
            Error::IndexOutOfRange {
                row: 1,
                index: 7,
                ..
            }
        ));
        let e = Skeleton::new(names(2), vec![None, None], vec![[0.0; 3]; 2], None).unwrap_err();
        assert!(e.to_string().contains("several roots"), "{e}");
    }

    #[test]
    fn rejects_bad_rows() {
        let e = Skeleton::new(
            vec!["a".into(), "a".into()],
            vec![None, Some(0)],
            vec![[0.0; 3]; 2],
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("twice"));
        let e = Skeleton::new(
            names(2),
            vec![None, Some(0)],
            vec![[0.0; 3], [f64::NAN, 0.0, 0.0]],
            None,
        )
        .unwrap_err();
        assert_eq!(
            e,
            Error::NonFinite {
                what: "rest_offsets".into(),
                row: 1
            }
        );
        let e = Skeleton::new(
            names(2),
            vec![None, Some(0)],
            vec![[0.0; 3]; 2],
            Some(vec![[0.0, 0.0, 0.0, 1.0], [10.0, 20.0, 30.0, 0.0]]),
        )
        .unwrap_err();
        assert!(e.to_string().contains("rest_rotations[1]"), "{e}");
        let e = Skeleton::new(names(2), vec![None], vec![[0.0; 3]; 2], None).unwrap_err();
        assert!(matches!(e, Error::Shape { .. }));
        assert!(Skeleton::new(vec![], vec![], vec![], None).is_err());
    }
}

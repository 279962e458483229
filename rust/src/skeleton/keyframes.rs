//! Based on: SPEC §8 (key-frames: per-joint rotations and root translation,
//! interpolated with quaternion slerp; translations linearly).

use crate::error::{Error, Result};
use crate::math::DQuat;

fn check_times(times: &[f64], n_values: usize, what: &str) -> Result<()> {
    if times.is_empty() {
        return Err(Error::Empty {
            what: format!("{what} key times"),
        });
    }
    if n_values != times.len() {
        return Err(Error::Shape {
            what: format!("{what} key values"),
            expected: format!("{} rows (one per key time)", times.len()),
            got: format!("{n_values} rows"),
        });
    }
    if let Some(i) = times.iter().position(|t| !t.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("{what} key times"),
            row: i,
        });
    }
    for (i, w) in times.windows(2).enumerate() {
        if w[1] <= w[0] {
            return Err(Error::invalid(format!(
                "{what} key times must increase strictly: times[{}] = {} is not after times[{i}] = {}",
                i + 1,
                w[1],
                w[0]
            )));
        }
    }
    Ok(())
}

/// Sample times: ±inf clamp to the first/last key like any time outside the keys,
/// but NaN has no place on the time line (it would index before the first key).
fn check_at(at: &[f64]) -> Result<()> {
    match at.iter().position(|t| t.is_nan()) {
        Some(row) => Err(Error::NonFinite {
            what: "sample times".into(),
            row,
        }),
        None => Ok(()),
    }
}

/// Key interval and weight for time `t` (clamped outside the keys).
fn locate(times: &[f64], t: f64) -> (usize, usize, f64) {
    let n = times.len();
    if n == 1 || t <= times[0] {
        return (0, 0, 0.0);
    }
    if t >= times[n - 1] {
        return (n - 1, n - 1, 0.0);
    }
    let k = times.partition_point(|&x| x <= t) - 1;
    let w = (t - times[k]) / (times[k + 1] - times[k]);
    (k, k + 1, w)
}

/// Sample a rotation track (key `times` #K strictly increasing, unit quaternions #K×4
/// `[x, y, z, w]`) at times #N by shortest-path slerp; held constant outside the keys.
pub fn sample_rotations(times: &[f64], keys: &[[f64; 4]], at: &[f64]) -> Result<Vec<[f64; 4]>> {
    check_times(times, keys.len(), "rotation")?;
    check_at(at)?;
    let qs = keys
        .iter()
        .enumerate()
        .map(|(i, k)| {
            super::skeleton::unit_quat(*k, "rotation keys", i)
                .map(|v| DQuat::from_xyzw(v[0], v[1], v[2], v[3]))
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(at
        .iter()
        .map(|&t| {
            let (a, b, w) = locate(times, t);
            if a == b {
                qs[a].to_array()
            } else {
                qs[a].slerp(qs[b], w).normalize().to_array()
            }
        })
        .collect())
}

/// Sample a vector track (#K×3) at times #N by linear interpolation; held constant
/// outside the keys.
pub fn sample_vectors(times: &[f64], keys: &[[f64; 3]], at: &[f64]) -> Result<Vec<[f64; 3]>> {
    check_times(times, keys.len(), "translation")?;
    check_at(at)?;
    if let Some(row) = keys.iter().position(|k| k.iter().any(|x| !x.is_finite())) {
        return Err(Error::NonFinite {
            what: "translation keys".into(),
            row,
        });
    }
    Ok(at
        .iter()
        .map(|&t| {
            let (a, b, w) = locate(times, t);
            std::array::from_fn(|k| keys[a][k] + w * (keys[b][k] - keys[a][k]))
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slerp_halfway_and_clamping() {
        let a = DQuat::IDENTITY.to_array();
        let b = DQuat::from_rotation_z(1.0).to_array();
        let s = sample_rotations(&[0.0, 2.0], &[a, b], &[-1.0, 1.0, 3.0]).unwrap();
        assert_eq!(s[0], a);
        let h = DQuat::from_rotation_z(0.5).to_array();
        assert!((0..4).all(|k| (s[1][k] - h[k]).abs() < 1e-12));
        assert!((0..4).all(|k| (s[2][k] - b[k]).abs() < 1e-12));
        // shortest path: -b is the same rotation
        let nb = [-b[0], -b[1], -b[2], -b[3]];
        let s2 = sample_rotations(&[0.0, 2.0], &[a, nb], &[1.0]).unwrap();
        let d: f64 = (0..4).map(|k| s2[0][k] * h[k]).sum();
        assert!((d.abs() - 1.0).abs() < 1e-12);
        let v = sample_vectors(&[0.0, 1.0], &[[0.0; 3], [2.0, 4.0, 6.0]], &[0.25]).unwrap();
        // NaN sample times are refused, not an index before the first key
        assert!(sample_rotations(&[0.0, 2.0], &[a, b], &[f64::NAN]).is_err());
        assert!(sample_vectors(&[0.0, 1.0], &[[0.0; 3]; 2], &[f64::NAN]).is_err());
        assert!(sample_vectors(&[0.0, 1.0], &[[0.0; 3], [f64::INFINITY; 3]], &[0.5]).is_err());
        let inf = sample_rotations(&[0.0, 2.0], &[a, b], &[f64::NEG_INFINITY, f64::INFINITY]);
        assert_eq!(inf.unwrap(), vec![a, b]);
        assert_eq!(v[0], [0.5, 1.0, 1.5]);
        assert!(sample_vectors(&[1.0, 1.0], &[[0.0; 3]; 2], &[0.0]).is_err());
        assert!(sample_vectors(&[0.0], &[[0.0; 3]; 2], &[0.0]).is_err());
    }
}

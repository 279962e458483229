//! Based on: SPEC §8 (BVH motion capture, any channel order): Euler angles ⇄ unit
//! quaternions. Angles are listed in channel order and applied in that order as a
//! product: channels `Z Y X` give `R = Rz(a0)·Ry(a1)·Rx(a2)` (column vectors), the BVH
//! convention.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::math::{DMat3, DQuat, DVec3};

/// A rotation channel order: three distinct axes (0 = X, 1 = Y, 2 = Z) in listed order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EulerOrder(pub [usize; 3]);

/// Parse an order such as `"ZYX"` or `"zxy"` (each of X, Y, Z exactly once).
pub fn parse_order(s: &str) -> Result<EulerOrder> {
    let up = s.to_ascii_uppercase();
    let b = up.as_bytes();
    let bad = || {
        Error::invalid(format!(
            "rotation order '{s}' must name each of X, Y and Z once (e.g. 'ZYX')"
        ))
    };
    if b.len() != 3 {
        return Err(bad());
    }
    let mut axes = [0usize; 3];
    for (k, c) in b.iter().enumerate() {
        axes[k] = match c {
            b'X' => 0,
            b'Y' => 1,
            b'Z' => 2,
            _ => return Err(bad()),
        };
    }
    if axes[0] == axes[1] || axes[1] == axes[2] || axes[0] == axes[2] {
        return Err(bad());
    }
    Ok(EulerOrder(axes))
}

fn axis(i: usize) -> DVec3 {
    [DVec3::X, DVec3::Y, DVec3::Z][i]
}

fn one(a: [f64; 3], order: EulerOrder) -> [f64; 4] {
    let mut q = DQuat::IDENTITY;
    for k in 0..3 {
        q *= DQuat::from_axis_angle(axis(order.0[k]), a[k].to_radians());
    }
    q.normalize().to_array()
}

/// Euler angles in degrees (#N×3, in channel order) → unit quaternions #N×4
/// `[x, y, z, w]`. Parallel over rows (independent, so deterministic).
pub fn euler_to_quat(angles: &[[f64; 3]], order: EulerOrder) -> Vec<[f64; 4]> {
    angles
        .par_iter()
        .with_min_len(1024)
        .map(|a| one(*a, order))
        .collect()
}

/// Unit quaternion → Euler angles in degrees, in channel order, such that
/// `euler_to_quat` gives the same rotation. Middle angle in [−90°, 90°]; at gimbal
/// lock the last angle is 0.
pub fn quat_to_euler(q: [f64; 4], order: EulerOrder) -> [f64; 3] {
    let rq = DQuat::from_xyzw(q[0], q[1], q[2], q[3]).normalize();
    let m = DMat3::from_quat(rq);
    let at = |r: usize, c: usize| m.col(c)[r];
    let [i, j, k] = order.0;
    // parity of the permutation (i, j, k): +1 for XYZ, YZX, ZXY
    let s = if (j + 3 - i) % 3 == 1 { 1.0 } else { -1.0 };
    let sb = (s * at(i, k)).clamp(-1.0, 1.0);
    let b = sb.asin();
    let (a, c) = if sb.abs() < 1.0 - 1e-12 {
        (
            (-s * at(j, k)).atan2(at(k, k)),
            (-s * at(i, j)).atan2(at(i, i)),
        )
    } else {
        // gimbal lock: c = 0, R = R_i(a) R_j(b)
        let qa = rq * DQuat::from_axis_angle(axis(j), b).inverse();
        let v = qa.to_array();
        (2.0 * v[i].atan2(v[3]), 0.0)
    };
    let wrap = |x: f64| {
        let d = x.to_degrees();
        if d > 180.0 {
            d - 360.0
        } else if d <= -180.0 {
            d + 360.0
        } else {
            d
        }
    };
    [wrap(a), b.to_degrees(), wrap(c)]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same_rotation(p: [f64; 4], q: [f64; 4]) -> bool {
        let d: f64 = (0..4).map(|k| p[k] * q[k]).sum();
        (d.abs() - 1.0).abs() < 1e-12
    }

    #[test]
    fn zyx_is_the_product_in_listed_order() {
        let o = parse_order("ZYX").unwrap();
        let q = euler_to_quat(&[[30.0, 20.0, 10.0]], o)[0];
        let want = DQuat::from_rotation_z(30f64.to_radians())
            * DQuat::from_rotation_y(20f64.to_radians())
            * DQuat::from_rotation_x(10f64.to_radians());
        assert!(same_rotation(q, want.to_array()));
    }

    #[test]
    fn round_trip_every_order_including_gimbal_lock() {
        for name in ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"] {
            let o = parse_order(name).unwrap();
            for a in [
                [10.0, 20.0, 30.0],
                [-170.0, 89.0, 45.0],
                [120.0, -60.0, -150.0],
                [33.0, 90.0, 0.0],
                [-20.0, -90.0, 0.0],
                [0.0, 0.0, 0.0],
            ] {
                let q = euler_to_quat(&[a], o)[0];
                let e = quat_to_euler(q, o);
                let q2 = euler_to_quat(&[e], o)[0];
                assert!(same_rotation(q, q2), "{name} {a:?} -> {e:?}");
            }
        }
    }

    #[test]
    fn bad_orders_are_rejected() {
        for s in ["XXY", "XY", "ABC", "XYZX"] {
            assert!(parse_order(s).is_err(), "{s}");
        }
        assert_eq!(parse_order("zxy").unwrap(), EulerOrder([2, 0, 1]));
    }
}

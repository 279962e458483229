//! The mapping diagnostic of the paper's fig. 9: one colour per high-res face.
//!
//! Based on: Sun et al. 2001, §4.3, fig. 9 (SPEC §2.2, last paragraph). A face whose
//! three vertices map to the same control triangle takes that triangle's colour; a
//! face whose vertices map to different control triangles is black. The colour of a
//! control triangle is a fixed hash of its index, every channel in 64..=255, so it is
//! never black and the same on every run.

use crate::error::{Error, Result};

/// The colour of control triangle `t` (never black).
#[inline]
pub fn triangle_colour(t: u32) -> [u8; 3] {
    // splitmix64 of the index: neighbouring indices get unrelated colours
    let mut z = (t as u64).wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    [0, 1, 2].map(|k| 64 + ((z >> (16 * k)) & 0xff) as u8 % 192)
}

/// Per-face colours `#F × 3` of a high-res mesh with faces `faces` (`#F × 3`) whose
/// vertices are bound to the control triangles `vertex_triangle` (`#V`). Errors when
/// a face refers to a vertex the binding does not have.
pub fn face_colours(vertex_triangle: &[u32], faces: &[[u32; 3]]) -> Result<Vec<[u8; 3]>> {
    faces
        .iter()
        .enumerate()
        .map(|(row, f)| {
            if let Some(&i) = f.iter().find(|&&i| i as usize >= vertex_triangle.len()) {
                return Err(Error::IndexOutOfRange {
                    what: "high-res faces".into(),
                    row,
                    index: i as u64,
                    len: vertex_triangle.len(),
                });
            }
            let t = f.map(|i| vertex_triangle[i as usize]);
            Ok(if t[0] == t[1] && t[1] == t[2] {
                triangle_colour(t[0])
            } else {
                [0, 0, 0]
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_triangle_gives_its_colour_else_black() {
        let c = face_colours(&[4, 4, 4, 7], &[[0, 1, 2], [1, 2, 3]]).unwrap();
        assert_eq!(c[0], triangle_colour(4));
        assert_eq!(c[1], [0, 0, 0]);
        assert!((0..10_000).all(|t| triangle_colour(t).iter().all(|&x| x >= 64)));
        assert_ne!(triangle_colour(0), triangle_colour(1));
        assert!(face_colours(&[0], &[[0, 0, 1]]).is_err());
    }
}

//! The sparse voxel grid of the fusion: 8³-voxel blocks allocated on demand in a
//! hash map, so that memory grows with the surface area, not the volume, and there is
//! no capacity to guess.
//!
//! Based on: SPEC §3 step 3 (Sun et al. 2001 §3.3: only voxels inside some normal
//! volume exist); the block layout follows voxel hashing (Nießner et al. 2013).
//!
//! Voxel `(i, j, k)` (integer coordinates, any sign) has its centre at
//! `(i, j, k)·h`. Block `(bi, bj, bk) = (i >> 3, j >> 3, k >> 3)`, local index
//! `(i & 7) + 8 (j & 7) + 64 (k & 7)`. A stored voxel is 12 bytes: fused offset `d`
//! (f32), fused weight `w` (f32, 0 = unobserved) and the fused unit normal,
//! octahedron-encoded in two i16.

use std::collections::HashMap;

use crate::error::{Error, Result};
use crate::math::DVec3;

/// Voxels along one block edge.
pub const BLOCK: i64 = 8;
/// Voxels per block.
pub const BLOCK_VOXELS: usize = 512;
/// Largest |voxel coordinate| the key packing allows (2²³ voxels each way).
pub const MAX_COORD: i64 = 1 << 23;

const KEY_BITS: u32 = 21;
const KEY_OFFSET: i64 = 1 << 20;
const KEY_MASK: u64 = (1 << KEY_BITS) - 1;

/// One voxel's fused state (12 bytes).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[repr(C)]
pub struct Voxel {
    /// fused offset to the surface along the normal (> 0 outside)
    pub d: f32,
    /// total weight of the fused candidates; 0 = unobserved
    pub w: f32,
    /// fused unit normal, octahedron-encoded
    pub n: [i16; 2],
}

/// A block of 8³ voxels.
pub type Block = [Voxel; BLOCK_VOXELS];

/// Encode a unit vector in two i16 (octahedral map, ≈ 1e-4 rad resolution).
#[inline]
pub fn encode_normal(n: DVec3) -> [i16; 2] {
    let s = n.x.abs() + n.y.abs() + n.z.abs();
    if !(s > 0.0 && s.is_finite()) {
        return [0, 0];
    }
    let (mut x, mut y) = (n.x / s, n.y / s);
    if n.z < 0.0 {
        let (ox, oy) = (x, y);
        x = (1.0 - oy.abs()) * if ox >= 0.0 { 1.0 } else { -1.0 };
        y = (1.0 - ox.abs()) * if oy >= 0.0 { 1.0 } else { -1.0 };
    }
    [snorm16(x), snorm16(y)]
}

/// `round(v · 32767)` (halves away from zero, as `f64::round`) clamped to ±32767, for
/// finite `v`; inline (`f64::round` is a libm call on baseline x86-64).
#[inline]
fn snorm16(v: f64) -> i16 {
    let v = (v * 32767.0).clamp(-32767.0, 32767.0);
    let t = v as i64; // towards zero; v − t is exact
    let f = v - t as f64;
    (t + (f >= 0.5) as i64 - (f <= -0.5) as i64) as i16
}

/// Decode [`encode_normal`] (unit length).
#[inline]
pub fn decode_normal(e: [i16; 2]) -> DVec3 {
    let x = e[0] as f64 / 32767.0;
    let y = e[1] as f64 / 32767.0;
    let z = 1.0 - x.abs() - y.abs();
    let (x, y) = if z < 0.0 {
        (
            (1.0 - y.abs()) * if x >= 0.0 { 1.0 } else { -1.0 },
            (1.0 - x.abs()) * if y >= 0.0 { 1.0 } else { -1.0 },
        )
    } else {
        (x, y)
    };
    DVec3::new(x, y, z).normalize_or_zero()
}

/// Pack block coordinates into a hash key (21 bits each).
#[inline]
pub fn block_key(b: [i64; 3]) -> u64 {
    (((b[0] + KEY_OFFSET) as u64 & KEY_MASK) << (2 * KEY_BITS))
        | (((b[1] + KEY_OFFSET) as u64 & KEY_MASK) << KEY_BITS)
        | ((b[2] + KEY_OFFSET) as u64 & KEY_MASK)
}

/// Inverse of [`block_key`].
#[inline]
pub fn key_block(k: u64) -> [i64; 3] {
    [
        ((k >> (2 * KEY_BITS)) & KEY_MASK) as i64 - KEY_OFFSET,
        ((k >> KEY_BITS) & KEY_MASK) as i64 - KEY_OFFSET,
        (k & KEY_MASK) as i64 - KEY_OFFSET,
    ]
}

/// Local index of voxel `(x, y, z)` in its block, each in `0..8`.
#[inline]
pub fn local_index(x: i64, y: i64, z: i64) -> usize {
    (x + BLOCK * (y + BLOCK * z)) as usize
}

/// Inverse of [`local_index`]: the coordinates `(x, y, z)` of local voxel `li`.
#[inline]
pub fn local_coords(li: usize) -> [i64; 3] {
    let i = li as i64;
    [i % BLOCK, (i / BLOCK) % BLOCK, i / (BLOCK * BLOCK)]
}

/// Sparse grid of 8³ blocks: a hash map from block key to a dense block index,
/// blocks stored in insertion order (deterministic for a fixed input order).
#[derive(Debug, Clone, Default)]
pub struct SparseGrid {
    index: HashMap<u64, u32>,
    keys: Vec<u64>,
    blocks: Vec<Box<Block>>,
}

/// Memory and occupancy of a grid.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GridStats {
    /// allocated blocks
    pub blocks: usize,
    /// allocated voxels (`blocks × 512`)
    pub voxels: usize,
    /// voxels with weight > 0
    pub observed_voxels: usize,
    /// bytes held by the grid (blocks, keys and the hash index)
    pub bytes: usize,
}

impl SparseGrid {
    /// An empty grid.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of allocated blocks.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    /// No block allocated.
    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }

    /// Block keys, in storage order: `#blocks`.
    pub fn keys(&self) -> &[u64] {
        &self.keys
    }

    /// Blocks, in storage order: `#blocks`.
    pub fn blocks(&self) -> &[Box<Block>] {
        &self.blocks
    }

    /// Blocks, mutable (for parallel per-block updates).
    pub fn blocks_mut(&mut self) -> &mut [Box<Block>] {
        &mut self.blocks
    }

    /// Dense index of the block with `key`, if allocated.
    #[inline]
    pub fn find(&self, key: u64) -> Option<u32> {
        self.index.get(&key).copied()
    }

    /// Dense index of the block with `key`, allocating an unobserved block if needed.
    pub fn get_or_insert(&mut self, key: u64) -> u32 {
        if let Some(&i) = self.index.get(&key) {
            return i;
        }
        let i = self.blocks.len() as u32;
        self.index.insert(key, i);
        self.keys.push(key);
        self.blocks.push(Box::new([Voxel::default(); BLOCK_VOXELS]));
        i
    }

    /// The voxel at integer coordinates `c`, if its block exists.
    #[inline]
    pub fn voxel(&self, c: [i64; 3]) -> Option<&Voxel> {
        let b = [c[0] >> 3, c[1] >> 3, c[2] >> 3];
        let i = self.find(block_key(b))?;
        Some(&self.blocks[i as usize][local_index(c[0] & 7, c[1] & 7, c[2] & 7)])
    }

    /// The voxels of weight > `min_weight`, in block order then local order:
    /// coordinates (voxel indices, centres at `c·h`) and states.
    pub fn observed(&self, min_weight: f32) -> Vec<([i64; 3], Voxel)> {
        let mut out = Vec::new();
        for (key, block) in self.keys.iter().zip(&self.blocks) {
            let b = key_block(*key);
            for (li, v) in block.iter().enumerate() {
                if v.w > min_weight {
                    let c = local_coords(li);
                    out.push(([0, 1, 2].map(|a| b[a] * BLOCK + c[a]), *v));
                }
            }
        }
        out
    }

    /// Whether any voxel has been observed (weight > 0).
    pub fn any_observed(&self) -> bool {
        self.blocks.iter().any(|b| b.iter().any(|v| v.w > 0.0))
    }

    /// Bytes held by the grid (blocks, keys and the hash index); cheap.
    pub fn bytes(&self) -> usize {
        // hashbrown: one (key, value) slot plus one control byte per bucket, buckets
        // ≥ 8/7 × entries
        let index_bytes = self.index.capacity() * (std::mem::size_of::<(u64, u32)>() + 1);
        self.blocks.len() * std::mem::size_of::<Block>()
            + self.blocks.capacity() * std::mem::size_of::<Box<Block>>()
            + self.keys.capacity() * 8
            + index_bytes
    }

    /// Occupancy and memory.
    pub fn stats(&self) -> GridStats {
        let observed = self
            .blocks
            .iter()
            .map(|b| b.iter().filter(|v| v.w > 0.0).count())
            .sum();
        GridStats {
            blocks: self.blocks.len(),
            voxels: self.blocks.len() * BLOCK_VOXELS,
            observed_voxels: observed,
            bytes: self.bytes(),
        }
    }
}

/// Check that voxel coordinates stay inside the packable range.
pub fn check_range(lo: [i64; 3], hi: [i64; 3], h: f64) -> Result<()> {
    for k in 0..3 {
        if lo[k] <= -MAX_COORD || hi[k] >= MAX_COORD {
            return Err(Error::invalid(format!(
                "the data extends over more than {MAX_COORD} voxels of size {h} from the \
                 origin along axis {k}; use a larger voxel size or move the data nearer \
                 the origin"
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn voxel_is_twelve_bytes_and_keys_round_trip() {
        assert_eq!(std::mem::size_of::<Voxel>(), 12);
        for b in [[0, 0, 0], [-1, 5, -300_000], [1_048_575, -1_048_576, 7]] {
            assert_eq!(key_block(block_key(b)), b);
        }
    }

    #[test]
    fn normals_round_trip() {
        for n in [
            DVec3::X,
            -DVec3::Z,
            DVec3::new(0.3, -0.5, -0.8).normalize(),
            DVec3::new(-0.1, 0.9, 0.2).normalize(),
        ] {
            let back = decode_normal(encode_normal(n));
            assert!((back - n).length() < 1e-4, "{n} {back}");
        }
    }

    #[test]
    fn snorm16_rounds_like_f64_round() {
        let want = |v: f64| (v * 32767.0).round().clamp(-32767.0, 32767.0) as i16;
        let mut vs = vec![
            0.0,
            -0.0,
            1.0,
            -1.0,
            1.5,
            -1.5,
            0.5 / 32767.0,
            -0.5 / 32767.0,
        ];
        for k in -40..40 {
            // halves and their neighbours
            let h = (k as f64 + 0.5) / 32767.0;
            vs.extend([
                h,
                f64::from_bits(h.to_bits() + 1),
                f64::from_bits(h.to_bits() - 1),
            ]);
        }
        vs.extend((0..2000).map(|i| ((i as f64) * 0.7548776662).sin()));
        for v in vs {
            assert_eq!(snorm16(v), want(v), "{v:e}");
        }
    }

    #[test]
    fn blocks_grow_on_demand() {
        let mut g = SparseGrid::new();
        let a = g.get_or_insert(block_key([0, 0, 0]));
        let b = g.get_or_insert(block_key([-1, 0, 0]));
        assert_eq!((a, b, g.get_or_insert(block_key([0, 0, 0]))), (0, 1, 0));
        g.blocks_mut()[1][local_index(7, 0, 0)].w = 1.0;
        assert_eq!(g.voxel([-1, 0, 0]).unwrap().w, 1.0);
        assert!(g.voxel([100, 0, 0]).is_none());
        let s = g.stats();
        assert_eq!((s.blocks, s.voxels, s.observed_voxels), (2, 1024, 1));
    }
}

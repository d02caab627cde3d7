//! Several frames' joints at once, one frame per lane (struct of arrays).
//!
//! Forward kinematics is a chain: a joint waits for its parent's product. Posing frames one
//! after another leaves the vector unit mostly idle (glam's products shuffle one quaternion
//! across a register). Here a value holds one component of [`LANES`] frames, so one vector
//! instruction does the same step of every frame.
//!
//! Each lane's arithmetic is glam's SSE2 product, operation for operation: the same products,
//! the same signs, the same sums in the same order. So on x86-64 without FMA (the default
//! target) a lane's result is bit-identical to glam's `Quat * Quat` and `Quat * Vec3A` of that
//! frame, and nothing downstream moves. The lanes are plain arrays; the compiler turns the
//! per-lane loops into vector instructions (no `unsafe`, any target).

use glam::{Quat, Vec3};

/// Frames side by side in one value by default: two SSE registers, or one AVX register.
pub const LANES: usize = 8;

/// `N` points or vectors, one per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Vec3Lanes<const N: usize = LANES> {
    pub x: [f32; N],
    pub y: [f32; N],
    pub z: [f32; N],
}

/// `N` unit quaternions, one per lane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct QuatLanes<const N: usize = LANES> {
    pub x: [f32; N],
    pub y: [f32; N],
    pub z: [f32; N],
    pub w: [f32; N],
}

impl<const N: usize> Vec3Lanes<N> {
    pub const ZERO: Self = Self {
        x: [0.0; N],
        y: [0.0; N],
        z: [0.0; N],
    };

    /// `v` in every lane.
    #[inline(always)]
    pub fn splat(v: Vec3) -> Self {
        Self {
            x: [v.x; N],
            y: [v.y; N],
            z: [v.z; N],
        }
    }

    #[inline(always)]
    pub fn set(&mut self, lane: usize, v: Vec3) {
        self.x[lane] = v.x;
        self.y[lane] = v.y;
        self.z[lane] = v.z;
    }

    #[inline(always)]
    pub fn get(&self, lane: usize) -> Vec3 {
        Vec3::new(self.x[lane], self.y[lane], self.z[lane])
    }

    /// Lane by lane `self += o` (glam's `Vec3A + Vec3A`).
    #[inline(always)]
    pub fn add_assign(&mut self, o: &Self) {
        for i in 0..N {
            self.x[i] += o.x[i];
            self.y[i] += o.y[i];
            self.z[i] += o.z[i];
        }
    }
}

impl<const N: usize> QuatLanes<N> {
    pub const IDENTITY: Self = Self {
        x: [0.0; N],
        y: [0.0; N],
        z: [0.0; N],
        w: [1.0; N],
    };

    #[inline(always)]
    pub fn set(&mut self, lane: usize, q: Quat) {
        self.x[lane] = q.x;
        self.y[lane] = q.y;
        self.z[lane] = q.z;
        self.w[lane] = q.w;
    }

    #[inline(always)]
    pub fn get(&self, lane: usize) -> Quat {
        Quat::from_xyzw(self.x[lane], self.y[lane], self.z[lane], self.w[lane])
    }

    /// Lane by lane `self * r`: glam's SSE2 `Quat * Quat` (sums grouped as it groups them).
    #[inline(always)]
    pub fn mul(&self, r: &Self) -> Self {
        let mut o = Self::IDENTITY;
        self.mul_into(r, &mut o);
        o
    }

    /// [`Self::mul`] written into `o`.
    #[inline(always)]
    pub fn mul_into(&self, r: &Self, o: &mut Self) {
        for i in 0..N {
            let (lx, ly, lz, lw) = (self.x[i], self.y[i], self.z[i], self.w[i]);
            let (rx, ry, rz, rw) = (r.x[i], r.y[i], r.z[i], r.w[i]);
            o.x[i] = (lw * rx + lx * rw) + (ly * rz - lz * ry);
            o.y[i] = (lw * ry - lx * rz) + (lz * rx + ly * rw);
            o.z[i] = (lw * rz + lx * ry) + (lz * rw - ly * rx);
            o.w[i] = (lw * rw - lx * rx) + (-(lz * rz) - ly * ry);
        }
    }

    /// Lane by lane `self * v`: glam's SSE2 `Quat * Vec3A`,
    /// `v (w² − |b|²) + b 2(v·b) + (b × v) 2w` with `b` the vector part.
    #[inline(always)]
    pub fn rotate(&self, v: &Vec3Lanes<N>) -> Vec3Lanes<N> {
        let mut o = Vec3Lanes::ZERO;
        self.rotate_into(v, &mut o);
        o
    }

    /// [`Self::rotate`] written into `o`.
    #[inline(always)]
    pub fn rotate_into(&self, v: &Vec3Lanes<N>, o: &mut Vec3Lanes<N>) {
        for i in 0..N {
            let (bx, by, bz, w) = (self.x[i], self.y[i], self.z[i], self.w[i]);
            let (vx, vy, vz) = (v.x[i], v.y[i], v.z[i]);
            let s = w * w - ((bx * bx + by * by) + bz * bz);
            let d = ((vx * bx + vy * by) + vz * bz) * 2.0;
            let w2 = w * 2.0;
            let (cx, cy, cz) = (by * vz - vy * bz, bz * vx - vz * bx, bx * vy - vx * by);
            o.x[i] = (vx * s + bx * d) + cx * w2;
            o.y[i] = (vy * s + by * d) + cy * w2;
            o.z[i] = (vz * s + bz * d) + cz * w2;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3A;

    /// Lane `k` of `v` as glam's 16-byte vector.
    fn vec3a<const N: usize>(v: &Vec3Lanes<N>, k: usize) -> Vec3A {
        Vec3A::from(v.get(k))
    }

    /// A deterministic spread of unit quaternions and vectors (no RNG crate needed here).
    fn samples(n: usize) -> (Vec<Quat>, Vec<Vec3>) {
        let mut s = 0x2545_f491_u32;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            (s as f32 / u32::MAX as f32) * 2.0 - 1.0
        };
        let q = (0..n)
            .map(|_| Quat::from_xyzw(next(), next(), next(), next()).normalize())
            .collect();
        let v = (0..n)
            .map(|_| Vec3::new(next(), next(), next()) * 0.4)
            .collect();
        (q, v)
    }

    fn lanes(q: &[Quat]) -> QuatLanes {
        let mut l = QuatLanes::IDENTITY;
        for (k, q) in q.iter().enumerate() {
            l.set(k, *q);
        }
        l
    }

    /// On glam's own SSE2 arithmetic the lanes are bit-identical to it; elsewhere (another
    /// target, or FMA) they agree to rounding.
    fn same(a: f32, b: f32) -> bool {
        if cfg!(all(target_arch = "x86_64", not(target_feature = "fma"))) {
            a.to_bits() == b.to_bits()
        } else {
            (a - b).abs() <= 1e-6
        }
    }

    #[test]
    fn products_and_rotations_are_glams_lane_for_lane() {
        let (qa, va) = samples(8 * 64);
        let (qb, _) = samples(8 * 64 + 3);
        for c in 0..64 {
            let r = c * LANES..(c + 1) * LANES;
            let (a, b) = (lanes(&qa[r.clone()]), lanes(&qb[3..][r.clone()]));
            let mut v = Vec3Lanes::<LANES>::ZERO;
            for (k, x) in va[r.clone()].iter().enumerate() {
                v.set(k, *x);
            }
            let (ab, av) = (a.mul(&b), a.rotate(&v));
            for k in 0..LANES {
                let want = qa[r.start + k] * qb[3 + r.start + k];
                let got = ab.get(k);
                for (g, w) in got.to_array().iter().zip(want.to_array()) {
                    assert!(same(*g, w), "product lane {k}: {got:?} vs {want:?}");
                }
                let want = qa[r.start + k] * Vec3A::from(va[r.start + k]);
                let got = vec3a(&av, k);
                for (g, w) in got.to_array().iter().zip(want.to_array()) {
                    assert!(same(*g, w), "rotation lane {k}: {got:?} vs {want:?}");
                }
            }
        }
    }
}

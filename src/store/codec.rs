//! Blob encoding: little-endian f32 arrays, independent of the host's byte order.

use glam::{Quat, Vec3};

/// Appends `v` as little-endian f32s.
pub fn put_f32s(out: &mut Vec<u8>, v: &[f32]) {
    out.reserve(v.len() * 4);
    for x in v {
        out.extend_from_slice(&x.to_le_bytes());
    }
}

/// Encodes vectors as 3 f32 each.
pub fn vec3s(v: &[Vec3]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 12);
    for p in v {
        put_f32s(&mut out, &p.to_array());
    }
    out
}

/// Encodes quaternions as 4 f32 each (x, y, z, w).
pub fn quats(v: &[Quat]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 16);
    for q in v {
        put_f32s(&mut out, &q.to_array());
    }
    out
}

/// Encodes plain f32s.
pub fn f32s(v: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(v.len() * 4);
    put_f32s(&mut out, v);
    out
}

/// A blob whose length does not fit its declared shape.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("blob of {len} bytes is not {count} × {width} f32")]
pub struct ShapeError {
    pub len: usize,
    pub count: usize,
    pub width: usize,
}

fn check(b: &[u8], count: usize, width: usize) -> Result<(), ShapeError> {
    if b.len() == count * width * 4 {
        Ok(())
    } else {
        Err(ShapeError {
            len: b.len(),
            count,
            width,
        })
    }
}

fn f32_at(c: &[u8], i: usize) -> f32 {
    f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]])
}

/// Decodes `count` vectors.
pub fn to_vec3s(b: &[u8], count: usize) -> Result<Vec<Vec3>, ShapeError> {
    check(b, count, 3)?;
    Ok(b.chunks_exact(12)
        .map(|c| Vec3::new(f32_at(c, 0), f32_at(c, 1), f32_at(c, 2)))
        .collect())
}

/// Decodes `count` quaternions (x, y, z, w).
pub fn to_quats(b: &[u8], count: usize) -> Result<Vec<Quat>, ShapeError> {
    check(b, count, 4)?;
    Ok(b.chunks_exact(16)
        .map(|c| Quat::from_xyzw(f32_at(c, 0), f32_at(c, 1), f32_at(c, 2), f32_at(c, 3)))
        .collect())
}

/// Decodes `count` f32s.
pub fn to_f32s(b: &[u8], count: usize) -> Result<Vec<f32>, ShapeError> {
    check(b, count, 1)?;
    Ok(b.chunks_exact(4).map(|c| f32_at(c, 0)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_and_is_little_endian() {
        let v = [Vec3::new(1.0, -2.5, 3.25), Vec3::splat(f32::MIN_POSITIVE)];
        let b = vec3s(&v);
        assert_eq!(&b[..4], &1.0f32.to_le_bytes());
        assert_eq!(to_vec3s(&b, 2).unwrap(), v);
        let q = [Quat::from_rotation_y(0.3), Quat::IDENTITY];
        assert_eq!(to_quats(&quats(&q), 2).unwrap(), q);
        assert_eq!(to_f32s(&f32s(&[0.5, 7.0]), 2).unwrap(), vec![0.5, 7.0]);
    }

    #[test]
    fn wrong_shapes_are_errors() {
        let b = vec3s(&[Vec3::ONE]);
        assert!(to_vec3s(&b, 2).is_err());
        assert!(to_quats(&b, 1).is_err());
        assert!(to_vec3s(&b[..11], 1).is_err());
    }
}

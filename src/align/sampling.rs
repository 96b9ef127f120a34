//! Sampling per-vertex signals of a spherical mesh on the equiangular grid.
//!
//! Each grid direction (see [`super::spherical_harmonics`] for the grid) is located on the spherical mesh with
//! [`MeshLocator::nearest_point`] (exact closest point of the inscribed planar triangles) and the signal is
//! interpolated barycentrically. With `supersample = s > 1` each pixel value is the average over an `s x s`
//! sub-grid of the pixel's `(theta, phi)` cell, weighted by `sin theta`, which approximates the area average
//! over the pixel (a cheap stand-in for exact area-weighted rasterisation that reduces aliasing).

use super::spherical_harmonics::{direction, grid_phi, grid_theta};
use crate::nearest_point::MeshLocator;
use crate::{Error, Result};

/// Samples several per-vertex channels of the mesh held by `locator` on the `2B x 2B` grid.
///
/// `channels`: each #V values (vertex order of the locator's mesh). Returns one grid per channel, row-major
/// `grid[j * 2B + k]` at `(theta_j, phi_k)`. `supersample`: sub-samples per pixel side (1 = pixel centre only).
///
/// # Errors
/// [`Error::InvalidOption`] when a channel's length differs from the vertex count, `bandwidth == 0` or
/// `supersample == 0`.
pub fn sample_equiangular(
    locator: &MeshLocator,
    channels: &[&[f64]],
    bandwidth: usize,
    supersample: usize,
) -> Result<Vec<Vec<f64>>> {
    let nv = locator.positions().len();
    if let Some(ch) = channels.iter().find(|c| c.len() != nv) {
        return Err(Error::InvalidOption {
            name: "signal",
            message: format!("signal has {} values but the mesh has {nv} vertices", ch.len()),
        });
    }
    if bandwidth == 0 || supersample == 0 {
        return Err(Error::InvalidOption {
            name: if bandwidth == 0 { "bandwidth" } else { "supersample" },
            message: "must be at least 1".into(),
        });
    }
    let n = 2 * bandwidth;
    let mut out = vec![vec![0.0; n * n]; channels.len()];
    let s = supersample;
    let dtheta = std::f64::consts::PI / n as f64;
    let dphi = 2.0 * std::f64::consts::PI / n as f64;
    let offsets: Vec<f64> = (0..s).map(|i| (i as f64 + 0.5) / s as f64 - 0.5).collect();
    let mut acc = vec![0.0; channels.len()];
    for j in 0..n {
        let t0 = grid_theta(bandwidth, j);
        for k in 0..n {
            let p0 = grid_phi(bandwidth, k);
            acc.iter_mut().for_each(|a| *a = 0.0);
            let mut wsum = 0.0;
            for &ot in &offsets {
                let t = t0 + ot * dtheta;
                let w = if s == 1 { 1.0 } else { t.sin() };
                for &op in &offsets {
                    let sp = locator.nearest_point(direction(t, p0 + op * dphi));
                    for (a, ch) in acc.iter_mut().zip(channels) {
                        *a += w * locator.interpolate(sp, ch);
                    }
                    wsum += w;
                }
            }
            for (o, a) in out.iter_mut().zip(&acc) {
                o[j * n + k] = a / wsum;
            }
        }
    }
    Ok(out)
}

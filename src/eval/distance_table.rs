//! A table of precomputed single-source distance fields, so that many maps onto one target are evaluated
//! with one set of geodesic solves instead of one set per map.
//!
//! Evaluating a map with the identity ground truth needs one distance field per target vertex (#V_t solves of
//! the heat method). A benchmark that evaluates 8 sources x 2 grids onto each Sumner target would repeat the
//! same #V_t fields 16 times; with a table they are computed once. Memory: #sources x #V x 4 bytes (the
//! fields are stored as `f32`: 208 MB for all 7207 fields of a Sumner cat). The `f32` rounding (relative
//! 6e-8) is far below the heat method's own error (about 1-3%).

use super::GeodesicSolver;
use crate::math::Real;
use crate::{Error, Progress, Result};

/// Marks a vertex without a tabulated field in [`DistanceTable::row_of`].
const NOT_TABULATED: u32 = u32::MAX;

/// Single-source distance fields of one mesh for a fixed set of source vertices, computed once by another
/// [`GeodesicSolver`] and served from memory. Implements [`GeodesicSolver`] for exactly those sources.
#[derive(Debug, Clone)]
pub struct DistanceTable {
    /// #V of the mesh.
    n: usize,
    faces: Vec<[usize; 3]>,
    /// Per vertex (#V): its row in `fields`, or [`NOT_TABULATED`].
    row_of: Vec<u32>,
    /// #rows x #V distances (model units), row-major.
    fields: Vec<f32>,
    method: &'static str,
}

impl DistanceTable {
    /// Computes the fields of `sources` (target vertex indices; duplicates are stored once) with `solver`.
    ///
    /// `progress` is told the fraction of fields done (stage "geodesics").
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for a source out of range or more than 2^32 - 1 sources; the solver's errors;
    /// [`Error::Cancelled`].
    pub fn new<G: GeodesicSolver + ?Sized>(solver: &G, sources: &[usize], progress: &Progress) -> Result<Self> {
        let n = solver.vertex_count();
        let mut distinct: Vec<usize> = sources.to_vec();
        distinct.sort_unstable();
        distinct.dedup();
        if let Some(&s) = distinct.iter().find(|&&s| s >= n) {
            return Err(Error::InvalidOption {
                name: "sources",
                message: format!("source vertex {s} out of range (mesh has {n} vertices)"),
            });
        }
        if distinct.len() >= NOT_TABULATED as usize {
            return Err(Error::InvalidOption { name: "sources", message: format!("{} sources is too many", distinct.len()) });
        }
        let mut row_of = vec![NOT_TABULATED; n];
        for (r, &s) in distinct.iter().enumerate() {
            row_of[s] = r as u32;
        }
        let mut fields = vec![0.0f32; distinct.len() * n];
        solver.visit_fields(&distinct, progress, &mut |r, field| {
            for (dst, &d) in fields[r * n..(r + 1) * n].iter_mut().zip(field) {
                *dst = d as f32;
            }
        })?;
        Ok(Self { n, faces: solver.faces().to_vec(), row_of, fields, method: solver.method_name() })
    }

    /// Whether every vertex of `sources` has a tabulated field (out-of-range vertices do not).
    pub fn covers(&self, sources: &[usize]) -> bool {
        sources.iter().all(|&s| self.row_of.get(s).is_some_and(|&r| r != NOT_TABULATED))
    }

    /// Number of tabulated fields.
    pub fn len(&self) -> usize {
        self.fields.len() / self.n.max(1)
    }

    /// Whether no field is tabulated.
    pub fn is_empty(&self) -> bool {
        self.fields.is_empty()
    }

    /// Bytes held by the fields.
    pub fn memory_bytes(&self) -> usize {
        self.fields.len() * std::mem::size_of::<f32>() + self.row_of.len() * std::mem::size_of::<u32>()
    }
}

impl GeodesicSolver for DistanceTable {
    fn vertex_count(&self) -> usize {
        self.n
    }

    fn faces(&self) -> &[[usize; 3]] {
        &self.faces
    }

    /// Hands out the tabulated fields (converted to `f64`).
    ///
    /// # Errors
    /// [`Error::InvalidOption`] for a source without a tabulated field; [`Error::Cancelled`].
    fn visit_fields(&self, sources: &[usize], progress: &Progress, visit: &mut dyn FnMut(usize, &[Real])) -> Result<()> {
        if let Some(&s) = sources.iter().find(|&&s| !self.covers(&[s])) {
            return Err(Error::InvalidOption {
                name: "sources",
                message: format!("vertex {s} has no field in this distance table ({} fields, {} vertices)", self.len(), self.n),
            });
        }
        let mut field = vec![0.0; self.n];
        let total = sources.len().max(1) as Real;
        for (i, &s) in sources.iter().enumerate() {
            if i % 1024 == 0 {
                progress.report("geodesics", i as Real / total)?;
            }
            let r = self.row_of[s] as usize;
            for (dst, &d) in field.iter_mut().zip(&self.fields[r * self.n..(r + 1) * self.n]) {
                *dst = Real::from(d);
            }
            visit(i, &field);
        }
        progress.report("geodesics", 1.0)?;
        Ok(())
    }

    fn method_name(&self) -> &'static str {
        self.method
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::{HeatGeodesics, HeatOptions};
    use crate::mesh::generate::icosphere;

    #[test]
    fn table_serves_the_solver_fields() {
        let mesh = icosphere(2);
        let heat = HeatGeodesics::new(&mesh, &HeatOptions::default()).unwrap();
        let sources = [5, 0, 17, 5];
        let table = DistanceTable::new(&heat, &sources, &Progress::none()).unwrap();
        assert_eq!(table.len(), 3);
        assert!(table.covers(&[0, 5, 17]));
        assert!(!table.covers(&[1]));
        assert!(!table.covers(&[mesh.vertex_count()]));
        let mut direct = Vec::new();
        heat.visit_fields(&[17, 0], &Progress::none(), &mut |_, f| direct.push(f.to_vec())).unwrap();
        let mut served = Vec::new();
        table.visit_fields(&[17, 0], &Progress::none(), &mut |_, f| served.push(f.to_vec())).unwrap();
        for (a, b) in direct.iter().zip(&served) {
            for (x, y) in a.iter().zip(b) {
                assert!((x - y).abs() <= 1e-6 * x.abs().max(1.0), "{x} vs {y}");
            }
        }
        assert!(matches!(table.visit_fields(&[1], &Progress::none(), &mut |_, _| {}), Err(Error::InvalidOption { .. })));
        assert!(DistanceTable::new(&heat, &[mesh.vertex_count()], &Progress::none()).is_err());
    }
}

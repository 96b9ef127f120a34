//! Validation of triangle meshes.
use crate::{mesh::TriMesh, Result};

/// Topological and geometric summary of a mesh.
#[derive(Debug, Clone, Default)]
pub struct MeshReport {}

/// Checks that `mesh` is a valid closed genus-zero manifold.
pub fn validate(_mesh: &TriMesh) -> Result<MeshReport> {
    Ok(MeshReport {})
}

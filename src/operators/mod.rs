//! Discrete differential operators on triangle meshes and the sparse linear algebra they need.

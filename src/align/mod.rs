//! Rotational alignment of two spheres over SO(3).

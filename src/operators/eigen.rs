//! Sparse symmetric generalised eigensolver (in progress).

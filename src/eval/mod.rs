//! Evaluation of correspondences: geodesic distances, normalised geodesic error, CQC curves.

//! Nearest point and point location on a triangle mesh (in progress).

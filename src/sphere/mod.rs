//! Spherical parameterisation: curvature flow, Moebius centring, authalic evolution.

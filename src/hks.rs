//! Heat kernel signatures.

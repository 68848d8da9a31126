//! Behaviour of the Light Meshes Method against exact visibility, analytic
//! values and the half-ball reference, on small scenes built from
//! triangles (brute-force ray casting, so every test stays fast).

mod analytic;
mod common;
mod contact;
mod convergence;
mod ct_ot;
mod determinism;
mod leaks;
mod lit;
mod memory;
mod numerics;
mod open_geometry;
mod templates;

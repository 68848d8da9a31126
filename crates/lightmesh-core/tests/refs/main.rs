//! The two reference renderers against closed forms, hard shadows and
//! each other: LMM's continuous limit (`LmmLimit`) and Monte Carlo sphere
//! lights (`AreaLightMc`). Scenes are a few boxes under brute-force ray
//! casting, so every test stays fast. `docs/references.md` quotes the
//! tables the convergence tests print (`--nocapture`).

mod area;
mod common;
mod limit;

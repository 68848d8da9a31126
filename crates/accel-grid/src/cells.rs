//! Cell contents stored CSR-style: one offset array and one flat array of
//! primitive ids for all cells of a lattice, built with the exact
//! triangle-box test against cells inflated by the grid's epsilon.

use std::fmt;

use geometry::{Aabb, Triangles, Vec3};

use crate::lattice::Lattice;
use crate::sat::tri_overlaps_box;
use crate::AccelError;

/// Relative (to the scene's largest extent) inflation of every cell box,
/// so that a triangle within rounding distance of a cell is stored in it.
/// A ray point computed from a t inside a cell's span is within a few ulps
/// of the cell; this margin is orders of magnitude larger, and small enough
/// not to add references.
const EPS_EXTENT: f32 = 1e-5;
/// Inflation relative to the largest coordinate magnitude, for scenes far
/// from the origin where ulps are large compared to the extent.
const EPS_MAGNITUDE: f32 = 32.0 * f32::EPSILON;
/// Floor for scenes of zero size (every triangle degenerate at one point).
const EPS_FLOOR: f32 = 1e-30;

/// Above this many cells the offset array alone would take 512 MiB.
pub(crate) const MAX_CELLS: usize = 1 << 27;
/// Above this many (cell, triangle) pairs the build would need gigabytes.
pub(crate) const MAX_REFERENCES: usize = 1 << 28;

/// The grid's box (the triangles' bounds grown by the epsilon, so that every
/// triangle lies strictly inside) and the epsilon.
pub(crate) fn grid_bounds(tris: &Triangles) -> Result<(Aabb, f32), AccelError> {
    let b = tris.bounds();
    if b.is_empty() {
        return Ok((Aabb::new(Vec3::ZERO, Vec3::ONE), EPS_FLOOR));
    }
    let magnitude = b.min.abs().max(b.max.abs()).max_element();
    let eps = (EPS_EXTENT * b.extent().max_element() + EPS_MAGNITUDE * magnitude).max(EPS_FLOOR);
    let padded = b.padded(eps);
    // Coordinates near f32::MAX overflow the extent; no cell size exists.
    if !padded.extent().is_finite() {
        return Err(AccelError::BoundsOverflow);
    }
    Ok((padded, eps))
}

/// Rejects input a grid cannot be built from.
pub(crate) fn check_input(tris: &Triangles, res: Option<[u32; 3]>) -> Result<(), AccelError> {
    if let Some(i) = tris
        .as_slice()
        .iter()
        .position(|t| !t.iter().all(|v| v.is_finite()))
    {
        return Err(AccelError::NonFinite(i as u32));
    }
    if let Some(r) = res {
        if r.iter().any(|&n| n == 0 || n > 4096) {
            return Err(AccelError::BadResolution(r));
        }
        check_cell_count(r)?;
    }
    Ok(())
}

pub(crate) fn check_cell_count(res: [u32; 3]) -> Result<(), AccelError> {
    let cells: usize = res.iter().map(|&r| r as usize).product();
    if cells > MAX_CELLS {
        return Err(AccelError::TooManyCells {
            resolution: res,
            limit: MAX_CELLS,
        });
    }
    Ok(())
}

/// Calls `f(cell)` for every cell of `l` whose box grown by `eps` meets the
/// triangle.
fn for_overlapped_cells(tri: &[Vec3; 3], l: &Lattice, eps: f32, mut f: impl FnMut(usize)) {
    let bb = Aabb::from_points(tri.iter().copied()).padded(eps);
    let [(x0, x1), (y0, y1), (z0, z1)] = l.index_range(&bb);
    if x0 == x1 && y0 == y1 && z0 == z1 {
        f(l.linear(x0, y0, z0));
        return;
    }
    for z in z0..=z1 {
        for y in y0..=y1 {
            for x in x0..=x1 {
                if tri_overlaps_box(tri, &l.cell_box(x, y, z).padded(eps)) {
                    f(l.linear(x, y, z));
                }
            }
        }
    }
}

/// The primitives of every cell of one lattice. Cell `c` holds
/// `prims[offsets[c]..offsets[c + 1]]`, in increasing id order.
#[derive(Clone, Debug, Default)]
pub(crate) struct Cells {
    pub offsets: Vec<u32>,
    pub prims: Vec<u32>,
}

impl Cells {
    /// Stores each primitive of `subset` in every cell of `l` it overlaps.
    pub fn build(
        tris: &[[Vec3; 3]],
        subset: impl Iterator<Item = u32>,
        l: &Lattice,
        eps: f32,
    ) -> Result<Cells, AccelError> {
        let n_cells = l.cell_count();
        let mut pairs: Vec<(u32, u32)> = Vec::new();
        for prim in subset {
            for_overlapped_cells(&tris[prim as usize], l, eps, |c| {
                pairs.push((c as u32, prim))
            });
            if pairs.len() > MAX_REFERENCES {
                return Err(AccelError::TooManyReferences {
                    limit: MAX_REFERENCES,
                });
            }
        }
        // Counting sort by cell; stable, so ids stay increasing in a cell
        // when `subset` is increasing.
        let mut offsets = vec![0u32; n_cells + 1];
        for &(c, _) in &pairs {
            offsets[c as usize + 1] += 1;
        }
        for i in 0..n_cells {
            offsets[i + 1] += offsets[i];
        }
        let mut cursor = offsets.clone();
        let mut prims = vec![0u32; pairs.len()];
        for &(c, p) in &pairs {
            let slot = &mut cursor[c as usize];
            prims[*slot as usize] = p;
            *slot += 1;
        }
        Ok(Cells { offsets, prims })
    }

    /// The primitives of cell `c`.
    #[inline]
    pub fn get(&self, c: usize) -> &[u32] {
        let a = self.offsets[c] as usize;
        let b = self.offsets[c + 1] as usize;
        &self.prims[a..b]
    }

    pub fn len_of(&self, c: usize) -> usize {
        (self.offsets[c + 1] - self.offsets[c]) as usize
    }

    pub fn memory_bytes(&self) -> usize {
        (self.offsets.capacity() + self.prims.capacity()) * std::mem::size_of::<u32>()
    }

    /// Keeps the contents of the cells for which `keep(c)` holds and empties
    /// the others.
    pub fn retain_cells(&mut self, keep: impl Fn(usize) -> bool) {
        let n = self.offsets.len() - 1;
        let mut offsets = Vec::with_capacity(n + 1);
        let mut prims = Vec::new();
        offsets.push(0);
        for c in 0..n {
            if keep(c) {
                prims.extend_from_slice(self.get(c));
            }
            offsets.push(prims.len() as u32);
        }
        self.offsets = offsets;
        self.prims = prims;
    }

    /// The offsets are monotone and end at the reference count.
    pub fn check_offsets(&self, n_cells: usize) -> Result<(), GridDefect> {
        if self.offsets.len() != n_cells + 1
            || self.offsets.first() != Some(&0)
            || self.offsets.last().map(|&o| o as usize) != Some(self.prims.len())
            || self.offsets.windows(2).any(|w| w[0] > w[1])
        {
            return Err(GridDefect::Offsets);
        }
        Ok(())
    }

    /// Checks cells `base .. base + cells of l`, which store lattice `l`: ids
    /// in range and strictly increasing within a cell, and every stored
    /// triangle really overlapping its cell (grown by twice `eps`).
    pub fn check_contents(
        &self,
        base: usize,
        tris: &[[Vec3; 3]],
        l: &Lattice,
        eps: f32,
        subgrid: Option<u32>,
    ) -> Result<(), GridDefect> {
        for z in 0..l.res[2] {
            for y in 0..l.res[1] {
                for x in 0..l.res[0] {
                    let c = l.linear(x, y, z);
                    let at = CellRef {
                        subgrid,
                        cell: c as u32,
                    };
                    let cell = self.get(base + c);
                    let grown = l.cell_box(x, y, z).padded(2.0 * eps);
                    for (i, &p) in cell.iter().enumerate() {
                        if p as usize >= tris.len() || (i > 0 && cell[i - 1] >= p) {
                            return Err(GridDefect::BadReference { at, prim: p });
                        }
                        if !tri_overlaps_box(&tris[p as usize], &grown) {
                            return Err(GridDefect::Spurious { at, prim: p });
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Appends the cells of `other` after the cells of `self`.
    pub fn append(&mut self, other: &Cells) {
        let shift = self.prims.len() as u32;
        if self.offsets.is_empty() {
            self.offsets.push(0);
        }
        self.offsets
            .extend(other.offsets.iter().skip(1).map(|&o| o + shift));
        self.prims.extend_from_slice(&other.prims);
    }
}

/// Calls `f(cell)` for every cell of `l` that triangle `tri` overlaps by
/// a margin the build cannot have missed: the cell grown by half the
/// epsilon, searched one cell beyond the triangle's bounds. The validators
/// require every such cell to hold the triangle.
pub(crate) fn for_cells_that_must_hold(
    tri: &[Vec3; 3],
    l: &Lattice,
    eps: f32,
    mut f: impl FnMut(usize) -> Result<(), GridDefect>,
) -> Result<(), GridDefect> {
    let bb = Aabb::from_points(tri.iter().copied());
    let [(x0, x1), (y0, y1), (z0, z1)] = l.index_range(&bb);
    let widen = |a: u32, b: u32, r: u32| (a.saturating_sub(1), (b + 1).min(r - 1));
    let (x0, x1) = widen(x0, x1, l.res[0]);
    let (y0, y1) = widen(y0, y1, l.res[1]);
    let (z0, z1) = widen(z0, z1, l.res[2]);
    for z in z0..=z1 {
        for y in y0..=y1 {
            for x in x0..=x1 {
                if tri_overlaps_box(tri, &l.cell_box(x, y, z).padded(0.5 * eps)) {
                    f(l.linear(x, y, z))?;
                }
            }
        }
    }
    Ok(())
}

/// A cell of a grid: `subgrid` is `None` for the first level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CellRef {
    pub subgrid: Option<u32>,
    pub cell: u32,
}

impl fmt::Display for CellRef {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.subgrid {
            Some(s) => write!(f, "cell {} of subgrid {}", self.cell, s),
            None => write!(f, "first-level cell {}", self.cell),
        }
    }
}

/// What `validate` found wrong with a built grid.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum GridDefect {
    #[error("cell offsets are not monotone or do not end at the reference count")]
    Offsets,
    #[error("{at}: reference to triangle {prim} is out of range or out of order")]
    BadReference { at: CellRef, prim: u32 },
    #[error("triangle {prim} overlaps {at} but is not stored there")]
    Missing { at: CellRef, prim: u32 },
    #[error("triangle {prim} is stored in {at} but does not overlap it")]
    Spurious { at: CellRef, prim: u32 },
    #[error("{at}: holds {count} triangles, more than the limit, and has no subgrid")]
    Overfull { at: CellRef, count: usize },
    #[error("{at}: has a subgrid and also direct triangles, or a bad subgrid index")]
    BadSubgrid { at: CellRef },
}

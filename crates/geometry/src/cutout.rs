//! Cut-outs: the parts of triangles an alpha mask removes (leaves cut out of
//! a quad, a fence's gaps, glTF's `alphaMode: MASK`, MTL's `map_d`).
//!
//! A hole is geometry, not appearance: a camera ray, a mirror's ray, a
//! shadow ray and a light point's ray must all pass through the same holes,
//! or a leaf would be seen cut out and cast the shadow of its whole quad.
//! So the mask lives beside the triangles ([`Triangles::with_cutouts`]) and
//! every accelerator asks [`Cutouts::keeps`] about a hit on a masked
//! triangle before it counts it. Nothing here knows where a mask came from:
//! the renderer builds [`Cutouts`] from its materials.
//!
//! A mask is one 8-bit channel of an image (an [`AlphaImage`]), read at full
//! resolution (no mip level: every ray, near or far, sees the same holes)
//! with bilinear or nearest filtering, and compared against a threshold. The
//! answer depends on the hit's barycentrics only, so it is as deterministic
//! as the hit itself.
//!
//! [`Triangles::with_cutouts`]: crate::Triangles::with_cutouts

use glam::Vec2;
use std::sync::Arc;

/// What a texture coordinate outside [0, 1] reads (glTF's sampler wrap
/// modes; an MTL map repeats unless `-clamp on`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Wrap {
    #[default]
    Repeat,
    ClampToEdge,
    MirroredRepeat,
}

impl Wrap {
    /// The coordinate in [0, 1] that `u` reads: its fraction (repeat), its
    /// fraction of a period of 2 mirrored (mirrored repeat), or `u` clamped.
    /// Applied before scaling to texels, so that a coordinate of 1e30 does
    /// not overflow the texel index.
    #[inline]
    pub fn fold(self, u: f32) -> f32 {
        // Most coordinates are inside already: no `floor` (a call on
        // x86-64's baseline) for them.
        if (0.0..=1.0).contains(&u) {
            return u;
        }
        match self {
            Wrap::Repeat => u - u.floor(),
            Wrap::ClampToEdge => u.clamp(0.0, 1.0),
            Wrap::MirroredRepeat => {
                let m = u - 2.0 * (0.5 * u).floor();
                if m > 1.0 {
                    2.0 - m
                } else {
                    m
                }
            }
        }
    }

    /// The texel index in [0, n) that index `i` reads.
    #[inline]
    pub fn index(self, i: i64, n: u32) -> u32 {
        let n = i64::from(n);
        // Most reads land inside the image: no division for them.
        if (0..n).contains(&i) {
            return i as u32;
        }
        let i = match self {
            Wrap::Repeat => i.rem_euclid(n),
            Wrap::ClampToEdge => i.clamp(0, n - 1),
            Wrap::MirroredRepeat => {
                let m = i.rem_euclid(2 * n);
                if m < n {
                    m
                } else {
                    2 * n - 1 - m
                }
            }
        };
        i as u32
    }
}

/// The texel of a `width` x `height` image whose square holds `uv`
/// (already folded into [0, 1] by [`Wrap::fold`]), wrapped: a nearest read.
#[inline]
pub fn nearest_texel(uv: Vec2, (width, height): (u32, u32), wrap: [Wrap; 2]) -> (u32, u32) {
    let x = wrap[0].index((uv.x * width as f32).floor() as i64, width);
    let y = wrap[1].index((uv.y * height as f32).floor() as i64, height);
    (x, y)
}

/// The four texel centres a bilinear read at `uv` blends, and its weights:
/// columns `x`, rows `y` (each wrapped), the fractions `fx` of `x[1]` and
/// `fy` of `y[1]`. One rule for colour textures and cut-out masks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bilinear {
    pub x: [u32; 2],
    pub y: [u32; 2],
    pub fx: f32,
    pub fy: f32,
}

impl Bilinear {
    /// The read at `uv` (already folded into [0, 1] by [`Wrap::fold`]) of
    /// a `width` x `height` image.
    #[inline]
    pub fn at(uv: Vec2, (width, height): (u32, u32), wrap: [Wrap; 2]) -> Bilinear {
        let s = uv.x * width as f32 - 0.5;
        let t = uv.y * height as f32 - 0.5;
        let (s0, t0) = (s.floor(), t.floor());
        let (x, y) = (s0 as i64, t0 as i64);
        Bilinear {
            x: [wrap[0].index(x, width), wrap[0].index(x + 1, width)],
            y: [wrap[1].index(y, height), wrap[1].index(y + 1, height)],
            fx: s - s0,
            fy: t - t0,
        }
    }
}

/// One 8-bit channel of an image, row-major from the top row (texture
/// coordinates with v down, as glTF has them).
#[derive(Clone, PartialEq, Eq)]
pub struct AlphaImage {
    width: u32,
    height: u32,
    values: Vec<u8>,
}

impl std::fmt::Debug for AlphaImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "AlphaImage({}x{})", self.width, self.height)
    }
}

impl AlphaImage {
    /// `None` unless `values` fills a non-empty `width` x `height` image.
    pub fn new(width: u32, height: u32, values: Vec<u8>) -> Option<AlphaImage> {
        let filled = values.len() == width as usize * height as usize;
        (width > 0 && height > 0 && filled).then_some(AlphaImage {
            width,
            height,
            values,
        })
    }

    /// A 1x1 image of `value`: a material cut everywhere or nowhere.
    pub fn constant(value: u8) -> AlphaImage {
        AlphaImage {
            width: 1,
            height: 1,
            values: vec![value],
        }
    }

    #[inline]
    fn at(&self, x: u32, y: u32) -> f32 {
        f32::from(self.values[(y * self.width + x) as usize])
    }

    /// The value at `uv` in [0, 255]: the texel whose square holds it, or
    /// the bilinear blend of the four texel centres around it.
    #[inline]
    fn read(&self, uv: Vec2, wrap: [Wrap; 2], nearest: bool) -> f32 {
        let uv = Vec2::new(wrap[0].fold(uv.x), wrap[1].fold(uv.y));
        let size = (self.width, self.height);
        if nearest {
            let (x, y) = nearest_texel(uv, size, wrap);
            return self.at(x, y);
        }
        let Bilinear { x, y, fx, fy } = Bilinear::at(uv, size, wrap);
        let top = self.at(x[0], y[0]) + (self.at(x[1], y[0]) - self.at(x[0], y[0])) * fx;
        let bottom = self.at(x[0], y[1]) + (self.at(x[1], y[1]) - self.at(x[0], y[1])) * fx;
        top + (bottom - top) * fy
    }
}

/// How the triangles of one material are cut: where `image`, read with
/// `wrap` and `nearest`, is below `threshold` (in the image's 0 to 255
/// units) there is a hole.
#[derive(Clone, Debug, PartialEq)]
pub struct CutoutMap {
    pub image: Arc<AlphaImage>,
    pub wrap: [Wrap; 2],
    /// Nearest-texel reads instead of bilinear ones.
    pub nearest: bool,
    /// Kept where the value read is at least this; above 255 everything is
    /// cut, at or below 0 nothing is.
    pub threshold: f32,
}

/// Which triangles of a [`Triangles`](crate::Triangles) are cut, and how.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cutouts {
    /// Per triangle: an index into `corners`, or [`Self::SOLID`].
    slot: Vec<u32>,
    /// Per masked triangle: the mask coordinates at its three corners and
    /// the index of its map.
    corners: Vec<([Vec2; 3], u32)>,
    maps: Vec<CutoutMap>,
}

impl Cutouts {
    const SOLID: u32 = u32::MAX;

    /// No triangle of `triangles` cut yet.
    pub fn new(triangles: usize) -> Cutouts {
        Cutouts {
            slot: vec![Self::SOLID; triangles],
            corners: Vec::new(),
            maps: Vec::new(),
        }
    }

    /// Adds a map for [`Self::cut`] to refer to, returning its index.
    pub fn add_map(&mut self, map: CutoutMap) -> u32 {
        self.maps.push(map);
        (self.maps.len() - 1) as u32
    }

    /// Cuts triangle `prim` by map `map`, read at `uv` at its three
    /// corners (already in the image's frame). Out-of-range indices are
    /// ignored (the caller built both from one scene).
    pub fn cut(&mut self, prim: u32, uv: [Vec2; 3], map: u32) {
        let (Some(slot), true) = (
            self.slot.get_mut(prim as usize),
            (map as usize) < self.maps.len(),
        ) else {
            return;
        };
        *slot = self.corners.len() as u32;
        self.corners.push((uv, map));
    }

    /// The number of triangles this was made for.
    pub fn len(&self) -> usize {
        self.slot.len()
    }

    pub fn is_empty(&self) -> bool {
        self.slot.is_empty()
    }

    /// Triangles with a mask.
    pub fn masked(&self) -> usize {
        self.corners.len()
    }

    /// Whether triangle `prim` has a mask (a hit on any other is kept
    /// without reading one).
    #[inline(always)]
    pub fn is_masked(&self, prim: u32) -> bool {
        self.slot
            .get(prim as usize)
            .is_some_and(|&s| s != Self::SOLID)
    }

    /// Whether the hit on triangle `prim` with barycentric weights `u`
    /// (vertex 1) and `v` (vertex 2) lies on what the mask keeps.
    #[inline]
    pub fn keeps(&self, prim: u32, u: f32, v: f32) -> bool {
        let Some(&slot) = self.slot.get(prim as usize) else {
            return true;
        };
        if slot == Self::SOLID {
            return true;
        }
        let (uv, map) = &self.corners[slot as usize];
        let m = &self.maps[*map as usize];
        let at = uv[0] * (1.0 - u - v) + uv[1] * u + uv[2] * v;
        // A NaN coordinate (a corrupt file the loader let through) reads
        // as kept: the triangle stays solid rather than vanishing.
        if !at.is_finite() {
            return true;
        }
        m.image.read(at, m.wrap, m.nearest) >= m.threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn checker() -> Arc<AlphaImage> {
        // 2x2: opaque top-left and bottom-right.
        Arc::new(AlphaImage::new(2, 2, vec![255, 0, 0, 255]).expect("filled"))
    }

    fn quad_cutouts(nearest: bool, threshold: f32, wrap: Wrap) -> Cutouts {
        let mut c = Cutouts::new(2);
        let map = c.add_map(CutoutMap {
            image: checker(),
            wrap: [wrap; 2],
            nearest,
            threshold,
        });
        // Triangle 1 maps (u, v) straight to the image's frame.
        c.cut(1, [Vec2::ZERO, Vec2::X, Vec2::Y], map);
        c
    }

    #[test]
    fn solid_triangles_keep_every_hit() {
        let c = quad_cutouts(true, 128.0, Wrap::Repeat);
        assert!(!c.is_masked(0));
        assert!(c.keeps(0, 0.9, 0.05));
        assert!(c.keeps(7, 0.5, 0.5), "out of range reads solid");
        assert_eq!(c.masked(), 1);
    }

    #[test]
    fn nearest_reads_the_texel_under_the_hit() {
        let c = quad_cutouts(true, 128.0, Wrap::Repeat);
        assert!(c.keeps(1, 0.25, 0.25)); // texel (0, 0)
        assert!(!c.keeps(1, 0.75, 0.25)); // texel (1, 0)
        assert!(!c.keeps(1, 0.25, 0.75)); // texel (0, 1)
    }

    #[test]
    fn bilinear_blends_texel_centres_before_the_threshold() {
        // Halfway between the centres of texels (0, 0) and (1, 0): 127.5.
        let at = |threshold| quad_cutouts(false, threshold, Wrap::ClampToEdge).keeps(1, 0.5, 0.25);
        assert!(at(127.0));
        assert!(!at(128.0));
        // At a texel centre the blend is the texel.
        let c = quad_cutouts(false, 254.0, Wrap::ClampToEdge);
        assert!(c.keeps(1, 0.25, 0.25));
    }

    #[test]
    fn thresholds_beyond_the_range_cut_all_or_nothing() {
        for (u, v) in [(0.1, 0.1), (0.8, 0.1), (0.3, 0.6)] {
            assert!(!quad_cutouts(false, 256.0, Wrap::Repeat).keeps(1, u, v));
            assert!(quad_cutouts(false, 0.0, Wrap::Repeat).keeps(1, u, v));
        }
    }

    #[test]
    fn far_coordinates_wrap_without_overflow() {
        let mut c = Cutouts::new(1);
        let map = c.add_map(CutoutMap {
            image: checker(),
            wrap: [Wrap::Repeat; 2],
            nearest: true,
            threshold: 128.0,
        });
        // Every corner at 1e30 + (0.25, 0.25) folds to a multiple of the
        // period; whatever it reads, it must not panic, and NaN reads solid.
        c.cut(0, [Vec2::splat(1e30); 3], map);
        let _ = c.keeps(0, 0.3, 0.3);
        let mut n = Cutouts::new(1);
        let map = n.add_map(CutoutMap {
            image: Arc::new(AlphaImage::constant(0)),
            wrap: [Wrap::Repeat; 2],
            nearest: false,
            threshold: 1.0,
        });
        n.cut(0, [Vec2::NAN; 3], map);
        assert!(n.keeps(0, 0.3, 0.3));
    }

    #[test]
    fn wrap_modes_index_as_specified() {
        let idx = |w: Wrap| [-3i64, -1, 0, 3, 4, 7, 8].map(|i| w.index(i, 4));
        assert_eq!(idx(Wrap::Repeat), [1, 3, 0, 3, 0, 3, 0]);
        assert_eq!(idx(Wrap::ClampToEdge), [0, 0, 0, 3, 3, 3, 3]);
        assert_eq!(idx(Wrap::MirroredRepeat), [2, 0, 0, 3, 3, 0, 0]);
        assert!(Wrap::Repeat.index(i64::MAX, 5) < 5);
        assert!(Wrap::MirroredRepeat.index(i64::MIN, 5) < 5);
        let fold = |w: Wrap, u: f32| w.fold(u);
        assert_eq!(fold(Wrap::Repeat, 2.25), 0.25);
        assert_eq!(fold(Wrap::Repeat, -0.25), 0.75);
        assert_eq!(fold(Wrap::MirroredRepeat, 1.25), 0.75);
        assert_eq!(fold(Wrap::MirroredRepeat, -0.25), 0.25);
        assert_eq!(fold(Wrap::MirroredRepeat, 2.25), 0.25);
        assert_eq!(fold(Wrap::ClampToEdge, -3.0), 0.0);
    }

    #[test]
    fn images_must_be_filled() {
        assert!(AlphaImage::new(2, 2, vec![0; 3]).is_none());
        assert!(AlphaImage::new(0, 0, vec![]).is_none());
    }
}

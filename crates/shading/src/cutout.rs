//! Cut-out materials: where an alpha mask says a surface is not there.
//!
//! A [`Cutout`] is what a loader read (glTF's `alphaMode: MASK` with its
//! cutoff, MTL's `map_d`, a scene file's `cutout_texture`): an image
//! channel, a factor and a cutoff. [`scene_cutouts`] turns the materials'
//! cut-outs into the [`geometry::Cutouts`] every accelerator reads, with
//! each triangle's texture coordinates already moved into the image's
//! frame. The holes are geometry from then on: camera rays, mirror rays,
//! shadow rays and the light mesh's rays all pass through them, and an
//! object with a masked triangle is open for LMM's `ct` (the effects plan
//! decides that).
//!
//! A mask is read at full resolution, bilinear unless the map asks for
//! nearest texels: the same holes for every ray, near or far. That is not
//! what a rasteriser's mip-mapped alpha test does (distant foliage thins
//! there); it is what keeps a shadow the shape of the leaf that casts it.

use std::sync::Arc;

use geometry::{AlphaImage, CutoutMap, Cutouts, Triangles};
use glam::Vec2;

use crate::effects::EffectsPlan;
use crate::texture::{Filter, Texture, TextureMap};
use crate::{Material, Scene};

/// Which channel of an image is the coverage.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Channel {
    /// The alpha channel (glTF; an RGBA `map_d`).
    #[default]
    Alpha,
    /// Rec. 709 luminance of the stored (sRGB) bytes: a grey mask image.
    Luminance,
    Red,
    Green,
    Blue,
}

/// Where a material's surface is; the rest is a hole.
#[derive(Clone, Debug, PartialEq)]
pub struct Cutout {
    /// The image whose channel is the coverage, read with the map's
    /// transform, wrap modes and magnification filter, at level 0.
    /// `None`: the coverage is `factor` everywhere.
    pub map: Option<TextureMap>,
    pub channel: Channel,
    /// Coverage is `factor` times the channel's value in [0, 1] (glTF's
    /// base colour alpha).
    pub factor: f32,
    /// The surface is kept where the coverage is at least this.
    pub cutoff: f32,
}

impl Cutout {
    /// glTF's default cutoff, and the one used for MTL's `map_d`.
    pub const DEFAULT_CUTOFF: f32 = 0.5;

    /// The channel `map_d`-like masks read when nothing names one: alpha
    /// if the image has any below opaque, else its luminance (a grey mask
    /// stores coverage as brightness).
    pub fn channel_of(texture: &Texture) -> Channel {
        if texture.has_alpha() {
            Channel::Alpha
        } else {
            Channel::Luminance
        }
    }

    /// The threshold on the channel's 0-to-255 values that `cutoff` and
    /// `factor` make: kept where `factor * value / 255 >= cutoff`.
    fn threshold(&self) -> f32 {
        if self.cutoff <= 0.0 {
            return f32::NEG_INFINITY;
        }
        // A NaN factor cuts everything, as a zero one does.
        if self.factor.is_nan() || self.factor <= 0.0 {
            return f32::INFINITY;
        }
        255.0 * self.cutoff / self.factor
    }

    /// The map the cut reads: none in a scene without texture coordinates
    /// (`textured` false), where the colour reads none either (a sprite's
    /// transparent corner texel would otherwise remove the whole object).
    fn map_read(&self, textured: bool) -> Option<&TextureMap> {
        self.map.as_ref().filter(|_| textured)
    }

    /// Whether the cut removes nothing anywhere, so that no triangle needs
    /// a test: a threshold at or below 0, or a constant coverage (no map
    /// read) at or above it.
    pub fn cuts_nothing(&self, textured: bool) -> bool {
        let t = self.threshold();
        t <= 0.0 || (self.map_read(textured).is_none() && t <= 255.0)
    }

    /// The mask image the cut reads, if any, as a key for counting
    /// distinct masks, with its bytes.
    pub fn mask_read(&self, textured: bool) -> Option<(*const Texture, Channel, usize)> {
        let map = self.map_read(textured)?;
        let (w, h) = map.texture.size();
        Some((
            Arc::as_ptr(&map.texture),
            self.channel,
            w as usize * h as usize,
        ))
    }
}

/// `material`'s cut-out if it removes something, in a scene with texture
/// coordinates (`textured`) or without.
pub fn cutting(material: &Material, textured: bool) -> Option<&Cutout> {
    material
        .cutout
        .as_ref()
        .filter(|c| !c.cuts_nothing(textured))
}

/// The holes of every triangle whose material has a cut-out (that cuts
/// something), or `None` when there is none. A triangle without texture
/// coordinates, in a scene with some, reads the image at (0, 0) all over,
/// as its colour does.
pub fn scene_cutouts(scene: &Scene) -> Option<Cutouts> {
    let textured = scene.uvs.is_some();
    let cuts = |m| cutting(m, textured);
    if !scene.materials.iter().any(|m| cuts(m).is_some()) {
        return None;
    }
    let _span = tracing::info_span!("cutouts").entered();
    let mut cutouts = Cutouts::new(scene.triangles.len());
    let mut images = ImageCache::default();
    let maps: Vec<Option<(u32, Option<&TextureMap>)>> = scene
        .materials
        .iter()
        .map(|m| {
            let c = cuts(m)?;
            let tm = c.map_read(textured);
            let map = match tm {
                Some(tm) => CutoutMap {
                    image: images.get(&tm.texture, c.channel),
                    wrap: tm.wrap,
                    nearest: tm.magnify == Filter::Nearest,
                    threshold: c.threshold(),
                },
                None => CutoutMap {
                    image: Arc::new(AlphaImage::constant(0)),
                    wrap: Default::default(),
                    nearest: true,
                    threshold: f32::INFINITY,
                },
            };
            Some((cutouts.add_map(map), tm))
        })
        .collect();
    for (t, &m) in scene.material_of.iter().enumerate() {
        let Some(Some((map, tm))) = maps.get(m as usize) else {
            continue;
        };
        let uv = scene
            .uvs
            .as_ref()
            .and_then(|uvs| uvs.get(t))
            .copied()
            .unwrap_or([Vec2::ZERO; 3]);
        let uv = match tm {
            Some(tm) => uv.map(|p| tm.transform.transform_point2(p)),
            None => uv,
        };
        cutouts.cut(t as u32, uv, *map);
    }
    (cutouts.masked() > 0).then_some(cutouts)
}

/// The triangles rays are cast against: the scene's, with the holes of
/// its cut-outs when the plan cuts them (not under `cutouts=off`).
pub fn ray_triangles(scene: &Scene, plan: &EffectsPlan) -> Triangles {
    let triangles = scene.triangles.clone();
    if !plan.cutouts {
        return triangles;
    }
    match scene_cutouts(scene) {
        Some(cutouts) => triangles.with_cutouts(cutouts),
        None => triangles,
    }
}

/// One [`AlphaImage`] per texture and channel, however many materials
/// read it.
#[derive(Default)]
struct ImageCache {
    made: Vec<(*const Texture, Channel, Arc<AlphaImage>)>,
}

impl ImageCache {
    fn get(&mut self, texture: &Arc<Texture>, channel: Channel) -> Arc<AlphaImage> {
        let key = Arc::as_ptr(texture);
        if let Some((_, _, image)) = self
            .made
            .iter()
            .find(|(p, c, _)| *p == key && *c == channel)
        {
            return Arc::clone(image);
        }
        let image = Arc::new(texture.channel(channel));
        self.made.push((key, channel, Arc::clone(&image)));
        image
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cut(factor: f32, cutoff: f32, map: bool) -> Cutout {
        let texture = Texture::from_rgba8("t", 1, 1, vec![[0, 0, 0, 255]]).expect("texture");
        Cutout {
            map: map.then(|| TextureMap::new(Arc::new(texture))),
            channel: Channel::Alpha,
            factor,
            cutoff,
        }
    }

    #[test]
    fn the_threshold_folds_factor_and_cutoff_together() {
        assert_eq!(cut(1.0, 0.5, true).threshold(), 127.5);
        assert_eq!(cut(0.5, 0.25, true).threshold(), 127.5);
        assert_eq!(cut(0.0, 0.5, true).threshold(), f32::INFINITY);
        assert_eq!(cut(f32::NAN, 0.5, true).threshold(), f32::INFINITY);
        assert_eq!(cut(0.3, 0.0, true).threshold(), f32::NEG_INFINITY);
    }

    #[test]
    fn constant_coverage_cuts_all_or_nothing() {
        assert!(cut(0.6, 0.5, false).cuts_nothing(true));
        assert!(!cut(0.4, 0.5, false).cuts_nothing(true));
        assert!(cut(0.4, 0.0, true).cuts_nothing(true));
        assert!(!cut(1.0, 0.5, true).cuts_nothing(true));
        // Without texture coordinates in the scene the map is not read:
        // the factor's alpha alone decides.
        assert!(cut(1.0, 0.5, true).cuts_nothing(false));
        assert!(!cut(0.4, 0.5, true).cuts_nothing(false));
    }
}

//! Geometry for lightmesh: rays, boxes, triangles and the pinhole camera.
//!
//! Main types: [`Ray`], [`Aabb`], [`Triangles`] (triangle soup stored for fast
//! intersection), [`WatertightRay`] with [`WatertightRay::intersect`] (Woop,
//! Benthin and Wald, JCGT 2013, with a half-open tie-break so that a ray
//! crossing a surface through a shared edge or vertex hits exactly one
//! triangle; with
//! [`WatertightRay::crossing`] also the [`Side`] it comes from, for winding
//! numbers), [`offset_ray_origin`]
//! and [`ray_offset`] (after Waechter and Binder, Ray Tracing Gems ch. 6, but
//! scaled by the largest coordinate of the point and of its triangle's
//! vertices, with no absolute floor, so that the offset scales with the
//! scene), [`Camera`], and
//! [`check_closed`] for the closedness check that LMM's `ct` mode needs,
//! and [`Cutouts`], the holes alpha masks cut in triangles, which every ray
//! must see alike.
//!
//! Architecture invariant: this crate does no I/O and knows nothing of
//! lights, materials, accelerators or file formats.

mod aabb;
mod camera;
mod cutout;
mod ray;
mod topology;
mod triangle;

pub use aabb::Aabb;
pub use camera::{Camera, CameraError};
pub use cutout::{nearest_texel, AlphaImage, Bilinear, CutoutMap, Cutouts, Wrap};
pub use glam::Vec3;
pub use ray::{offset_ray_origin, ray_offset, ray_offset_bound, Ray};
pub use topology::{check_closed, shells, ClosedReport};
pub use triangle::{
    unit_direction, Crossing, PackedTriangle, Side, TriHit, Triangles, WatertightRay,
};

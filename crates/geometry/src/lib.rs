//! Geometry for lightmesh: rays, boxes, triangles and the pinhole camera.
//!
//! Main types: [`Ray`], [`Aabb`], [`Triangles`] (triangle soup stored for fast
//! intersection), [`WatertightRay`] with [`WatertightRay::intersect`] (Woop,
//! Benthin and Wald, JCGT 2013, with a half-open tie-break so that a ray
//! through a shared edge or vertex hits exactly one triangle), [`offset_ray_origin`]
//! (Waechter and Binder, Ray Tracing Gems ch. 6), [`Camera`], and
//! [`check_closed`] for the closedness check that LMM's `ct` mode needs.
//!
//! Architecture invariant: this crate does no I/O and knows nothing of
//! lights, materials, accelerators or file formats.

mod aabb;
mod camera;
mod ray;
mod topology;
mod triangle;

pub use aabb::Aabb;
pub use camera::{Camera, CameraError};
pub use glam::Vec3;
pub use ray::{offset_ray_origin, ray_offset, ray_offset_bound, Ray};
pub use topology::{check_closed, ClosedReport};
pub use triangle::{PackedTriangle, TriHit, Triangles, WatertightRay};

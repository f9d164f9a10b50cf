//! Mesh connectivity and the small amount of vector algebra everything else shares.
//!
//! Connectivity is kept apart from positions: a [`tet::RestFaces`] table is built once from
//! the tets and the rest-vertex identification, and then serves every frame of an animation.

pub mod bvh;
pub mod inside;
pub mod predicates;
pub mod tet;
pub mod tri;
pub mod union_find;
pub mod vec3;

pub use union_find::UnionFind;
pub use vec3::Vec3;

//! The flexible Generic Transport Model of Tuzcu & Nguyen, "Modeling and Control of Generic
//! Transport Model", AIAA 2010-2622, as documented in docs/model.md.
//!
//! Modules follow the sections of docs/model.md: [`frames`] (§1), [`data`] (§2, §11), [`structure`]
//! (§3–5: shape functions, kinematics, mass and stiffness), [`modal`] (§8–9). A [`Model`] is
//! built once from a data set and never mutated.

#![warn(missing_docs)]

pub mod aero;
pub mod atmosphere;
pub mod data;
pub mod dynamics;
pub mod flutter;
pub mod frames;
pub mod integrate;
pub mod linalg;
pub mod linear;
pub mod modal;
pub mod model;
pub mod paper;
pub mod sample;
pub mod sim;
pub mod structure;
pub mod trim;

pub use model::{Model, ModelError, ModelOptions, Support};

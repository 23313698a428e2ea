//! # granflow-core
//!
//! The physics of granflow, with no I/O: normal contact laws ([`contact`]),
//! the two-body collision solver ([`collision`]), damping calibration and
//! contact times ([`calibrate`]), the shared time integrator ([`integrate`]),
//! and reference models the code is checked against ([`reference`]).
//! The sheared-box engine ([`engine`]) builds on the Lees–Edwards box ([`domain`]),
//! the particle store ([`particles`]), neighbour lists ([`neighbor`]),
//! packings and size distributions ([`scene`]) and measurements ([`measure`]);
//! its full state is saved and resumed to the bit through [`checkpoint`].
//!
//! Conventions follow Ji & Shen (2006), *Effect of contact force models on
//! granular flow dynamics*, J. Eng. Mech. 132(11):1252; SI units throughout.

pub mod calibrate;
pub mod checkpoint;
pub mod collision;
pub mod contact;
pub mod domain;
pub mod engine;
pub mod error;
pub mod integrate;
pub mod measure;
pub mod neighbor;
pub mod particles;
pub mod reference;
pub mod scene;
mod simd;

pub use error::{Error, Result};

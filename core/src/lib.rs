//! Runtime core of **delaycomp**: per-frame, allocation-free transport-delay
//! compensators for human-in-the-loop simulators (NASA/CR-2007-215095).
//!
//! Each filter is designed elsewhere (the Python package, or by hand) and
//! described by a JSON design ([`spec`]); [`filter::Filter`] runs it on any
//! number of independent channels. The same object is exposed to C
//! ([`ffi`], header `include/delaycomp.h`) and to Python (`delaycomp._core`).
//!
//! Equation numbers refer to the report.

pub mod adaptive;
pub mod change;
pub mod bridge;
pub mod delay;
pub mod error;
pub mod ffi;
pub mod fgnetfdm;
pub mod filter;
pub mod iir;
pub mod pose;
pub mod spec;
pub mod spike;
pub mod stage;
pub mod statespace;
pub mod velocity;
pub mod json;
pub mod scheduled;

#[cfg(feature = "python")]
#[allow(unsafe_code)]
mod python;
#[cfg(feature = "python")]
#[allow(unsafe_code)]
mod python_bridge;

pub use error::{Error, Result};
pub use filter::Filter;

/// The piloted closed loop per frame (observation, visual path, pilots, logs).
pub mod piloted_loop;

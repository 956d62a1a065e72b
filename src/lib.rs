//! # pourlab — the pure core
//!
//! Numerics for teaching a robot arm to pour, after Nemec et al. (Humanoids 2009) and
//! Tamosiunaite et al. (RAS 2011):
//!
//! * [`dmp`] — second- and third-order (filtered) discrete dynamic movement primitives,
//!   several degrees of freedom sharing one phase, precomputed basis activations, Euler
//!   integration, sequencing of primitives from the full state of the previous one.
//! * [`lfd`] — learning a primitive from a sampled demonstration: numerical
//!   differentiation, the target forcing term `f*` (RAS / Humanoids eq. 7), global least
//!   squares, recursive least squares and locally weighted regression.
//! * [`pouring`] — the Bernoulli pouring model (RAS eq. 3–6) with documented geometry,
//!   per-step target and spill volumes and the simulation / robot costs (RAS eq. 13, 14).
//! * [`rng`] — the one random number generator the project uses, seeded explicitly.
//!
//! ## What this crate does not do
//!
//! It performs no I/O (no files, sockets, terminals), reads no clock and spawns no
//! threads. Time enters only as an argument (`dt`, `now`), randomness only through a
//! seeded [`rng::Rng`] passed in. The same seed and inputs give bit-identical results on
//! every platform and thread count. Drivers, user interfaces, file formats on disk and
//! parallelism live in the `pourlab-hardware` and `pourlab-ui` crates, which depend on
//! this one and never the other way round.
//!
//! Numerical failure is reported as a typed error or an `Option`, never a panic.

pub mod dmp;
pub mod error;
pub mod experiments;
pub mod kinematics;
pub mod learn;
pub mod lfd;
pub mod pouring;
pub mod rng;
pub mod session;
pub mod task;
pub mod two_phase;

pub use error::ParamError;

//! # pourlab-hardware
//!
//! Drivers for the laboratory scale (MT-SICS) and the PA-10 arm bridge, device
//! simulators and the trajectory safety gate. **Not implemented yet**: the hardware
//! issue fills this crate in. It exists now so that the workspace has its final shape and
//! the dependency direction `ui → hardware → core` is fixed from the start.
//!
//! It will be a thin shell: it reads the clock, feeds events into the core's session state
//! machine and carries out the commands that come back.

/// Name of the crate, so that the binary can report which hardware layer it links.
pub const CRATE: &str = "pourlab-hardware";

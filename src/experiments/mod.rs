//! The papers' experiments as pure functions: each takes its configuration and a seed
//! and returns the numbers a figure is drawn from. Writing CSV/PNG files, progress bars
//! and spreading runs over threads is the binary's job (`pourlab-ui`).

pub mod fig2;
pub mod findings;
pub mod hoap3;
pub mod learning;
pub mod robot;
pub mod summary;

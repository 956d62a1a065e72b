//! The simulated lab in one call: a scale simulator (on TCP and/or a pseudo-terminal) and
//! a bridge simulator (on TCP) sharing one [`Bench`], so the scale weighs what the
//! simulated pour put in the glass. `pourlab sim-hardware` and the end-to-end tests start
//! the lab through here.

use std::net::SocketAddr;
use std::path::PathBuf;

use pourlab::session::config::SessionConfig;
use pourlab::session::safety::{Pose, SafetyLimits};

use crate::bench::Bench;
use crate::faults::{FaultSpec, FaultSpecError};
use crate::sim_bridge::{BRIDGE_FAULTS, BridgeSim, BridgeSimServer, serve_bridge_tcp};
use crate::sim_scale::{
    SCALE_FAULTS, ScaleSim, ScaleSimServer, scale_default_faults, serve_scale_pty, serve_scale_tcp,
};

/// Which simulators [`Lab::start`] starts, where they listen, and the faults, seed, pace and
/// set-up they share.
#[derive(Debug, Clone)]
pub struct LabOptions {
    /// Address for the scale on TCP (`127.0.0.1:0` picks a free port), if any.
    pub scale_tcp: Option<String>,
    /// Also (or only) the scale on a pseudo-terminal.
    pub scale_pty: bool,
    /// Address for the bridge on TCP, if any.
    pub robot_tcp: Option<String>,
    /// The `--faults` spec for both devices (`scale.`/`robot.` prefixes pick one); the
    /// scale's defaults (one false zero in twenty, ±10 g) apply to whatever it leaves out.
    pub faults: String,
    /// Seed of every injected fault and every noise draw.
    pub seed: u64,
    /// Simulated time runs this many times faster than the wall clock (1: real time).
    pub time_scale: f64,
    /// The pouring set-up: geometry, the bottle's fill and the arm's start pose.
    pub session: SessionConfig,
    /// The limits the bridge enforces itself.
    pub limits: SafetyLimits,
}

impl LabOptions {
    /// Both devices on free loopback ports, default faults, real time.
    pub fn loopback(session: SessionConfig) -> Self {
        Self {
            scale_tcp: Some("127.0.0.1:0".into()),
            scale_pty: false,
            robot_tcp: Some("127.0.0.1:0".into()),
            faults: String::new(),
            seed: 1,
            time_scale: 1.0,
            session,
            limits: SafetyLimits::default(),
        }
    }
}

/// The lab could not be started.
#[derive(Debug, thiserror::Error)]
pub enum LabError {
    /// An item of the `--faults` spec cannot be read, or names a fault or setting no device knows.
    #[error(transparent)]
    Faults(#[from] FaultSpecError),
    /// A simulator refused its settings.
    #[error("{0}")]
    Settings(String),
    /// A server could not be started.
    #[error("starting the {what}: {source}")]
    Io {
        /// The server that failed, as the message names it (e.g. `"scale simulator on TCP"`).
        what: &'static str,
        /// The I/O error: the address could not be bound, the pseudo-terminal not opened, etc.
        source: std::io::Error,
    },
    /// The options ask for no scale (TCP or pty) and no bridge.
    #[error("nothing to simulate: give --scale-tcp, --scale-pty or --robot-tcp")]
    Nothing,
}

/// The running simulators; dropping it stops them.
pub struct Lab {
    /// What the scale is weighing.
    pub bench: Bench,
    scale_tcp: Option<ScaleSimServer>,
    scale_pty: Option<ScaleSimServer>,
    robot: Option<BridgeSimServer>,
    faults: (FaultSpec, FaultSpec),
}

impl Lab {
    /// Starts what `opts` asks for.
    pub fn start(opts: &LabOptions) -> Result<Self, LabError> {
        if opts.scale_tcp.is_none() && !opts.scale_pty && opts.robot_tcp.is_none() {
            return Err(LabError::Nothing);
        }
        let mut specs =
            FaultSpec::parse_for_devices(&opts.faults, &[("scale", SCALE_FAULTS), ("robot", BRIDGE_FAULTS)])?
                .into_iter();
        let scale_faults = specs.next().unwrap_or_default().with_defaults(&scale_default_faults());
        let robot_faults = specs.next().unwrap_or_default();
        let bench = Bench::default();
        let scale = |what| {
            ScaleSim::new(bench.clone(), scale_faults.clone(), opts.seed, opts.time_scale)
                .map_err(|e| LabError::Settings(format!("{what}: {e}")))
        };
        let scale_tcp = match &opts.scale_tcp {
            Some(addr) => Some(
                serve_scale_tcp(scale("scale simulator")?, addr)
                    .map_err(|source| LabError::Io { what: "scale simulator on TCP", source })?,
            ),
            None => None,
        };
        let scale_pty = if opts.scale_pty {
            Some(
                serve_scale_pty(scale("scale simulator")?)
                    .map_err(|source| LabError::Io { what: "scale simulator on a pseudo-terminal", source })?,
            )
        } else {
            None
        };
        let robot = match &opts.robot_tcp {
            Some(addr) => {
                let task = &opts.session.schedule.task;
                let s = task.start;
                let sim = BridgeSim::new(
                    bench.clone(),
                    task.geometry.clone(),
                    opts.session.fill_g,
                    Pose::new(s[0], s[1], s[2]),
                    opts.limits.clone(),
                    robot_faults.clone(),
                    opts.seed,
                    opts.time_scale,
                );
                sim.validate().map_err(LabError::Settings)?;
                Some(serve_bridge_tcp(sim, addr).map_err(|source| LabError::Io { what: "bridge simulator", source })?)
            }
            None => None,
        };
        Ok(Self { bench, scale_tcp, scale_pty, robot, faults: (scale_faults, robot_faults) })
    }

    /// The scale's TCP address.
    pub fn scale_addr(&self) -> Option<SocketAddr> {
        self.scale_tcp.as_ref().and_then(ScaleSimServer::addr)
    }

    /// The scale's pseudo-terminal (`/dev/pts/N`).
    pub fn scale_pty(&self) -> Option<PathBuf> {
        self.scale_pty.as_ref().and_then(ScaleSimServer::pty_path)
    }

    /// The bridge's TCP address.
    pub fn robot_addr(&self) -> Option<SocketAddr> {
        self.robot.as_ref().map(BridgeSimServer::addr)
    }

    /// The faults in force, for the scale and the bridge.
    pub fn faults(&self) -> (&FaultSpec, &FaultSpec) {
        (&self.faults.0, &self.faults.1)
    }

    /// Stops the scale and bridge servers that were started and joins their threads.
    pub fn stop(self) {
        if let Some(s) = self.scale_tcp {
            s.stop();
        }
        if let Some(s) = self.scale_pty {
            s.stop();
        }
        if let Some(r) = self.robot {
            r.stop();
        }
    }
}

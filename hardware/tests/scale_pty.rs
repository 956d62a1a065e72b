//! The scale simulator on a pseudo-terminal and the client over `serial://<pty>`: the
//! serial code path end to end. One test: `TTYPort::pair` is not thread-safe, so pty
//! tests in this binary must not run in parallel — add steps here rather than tests.

use std::time::Duration;

use pourlab::session::protocol::{ReadMode, RequestId, ScaleCommand, ScaleEvent};
use pourlab_hardware::bench::Bench;
use pourlab_hardware::faults::FaultSpec;
use pourlab_hardware::link::{Endpoint, SerialSettings};
use pourlab_hardware::scale::{ScaleClient, ScaleSettings};
use pourlab_hardware::sim_scale::{SCALE_FAULTS, ScaleSim, serve_scale_pty};

const WAIT: Duration = Duration::from_secs(5);

#[test]
fn client_identifies_tares_and_reads_over_a_pty() {
    let bench = Bench::default();
    let spec = FaultSpec::parse("noise-g:0,cr-only", SCALE_FAULTS).unwrap();
    let server = serve_scale_pty(ScaleSim::new(bench.clone(), spec, 3, 10.0).unwrap()).unwrap();
    let path = server.pty_path().unwrap().to_string_lossy().into_owned();
    assert!(server.addr().is_none());
    let endpoint = Endpoint::Serial { path: path.clone(), settings: SerialSettings::default() };
    assert_eq!(endpoint.to_string(), format!("serial://{path}?baud=9600"));
    let settings =
        ScaleSettings { stable_timeout_s: 2.0, tare_timeout_s: 2.0, identify_timeout_s: 2.0, ..Default::default() };
    let c = ScaleClient::spawn(endpoint, settings);
    let next = || c.recv_event_timeout(WAIT).unwrap_or_else(|| panic!("no event within {WAIT:?}: {}", c.describe()));

    match next() {
        ScaleEvent::Connected { device } => {
            assert_eq!(device, "MT-SICS scale SN 0123456789 (pourlab-sim 5100 g time-scale=10)")
        }
        other => panic!("{other:?}"),
    }
    assert!(c.describe().contains(&format!("serial://{path}")), "{}", c.describe());
    c.send(&ScaleCommand::Tare { id: RequestId(1) });
    assert_eq!(next(), ScaleEvent::Tared { id: RequestId(1), tare_g: 152.0 });
    bench.pour(75.5);
    c.send(&ScaleCommand::Read { id: RequestId(2), mode: ReadMode::Stable });
    assert_eq!(next(), ScaleEvent::Reading { id: RequestId(2), grams: 75.5, stable: true, mode: ReadMode::Stable });
    c.send(&ScaleCommand::Read { id: RequestId(3), mode: ReadMode::Immediate });
    assert_eq!(next(), ScaleEvent::Reading { id: RequestId(3), grams: 75.5, stable: true, mode: ReadMode::Immediate });
    drop(c);
    server.stop();
}

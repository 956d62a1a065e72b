//! `pourlab sim-hardware` and `pourlab run --scale … --robot …` as a user runs them: the
//! simulators in one process, a session through the real drivers in another, over
//! loopback TCP and a pseudo-terminal.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Output, Stdio};

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/sim-robot.ron");

struct Sim {
    child: Child,
    scale_tcp: String,
    scale_pty: Option<String>,
    robot: String,
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A hardware config with both watchdogs at 2 s against 0.1 s heartbeats (20×: a loaded
/// test machine must not trip them).
const HW: &str = "(robot: (watchdog_s: 2.0))";
const SIM_WATCHDOG: &str = "watchdog-s:2";

fn hardware_config(dir: &std::path::Path) -> String {
    let p = dir.join("hw-test.ron");
    std::fs::write(&p, HW).unwrap();
    p.to_str().unwrap().to_string()
}

/// The shipped session config with its timeouts (session time, which runs 10× faster
/// here) scaled up 10×, so they mean the wall time they mean in the lab.
fn scaled_config(dir: &std::path::Path) -> String {
    let mut cfg: pourlab::session::config::SessionConfig =
        ron::from_str(&std::fs::read_to_string(CONFIG).unwrap()).unwrap();
    let t = &mut cfg.timeouts;
    for x in [&mut t.tare_s, &mut t.upload_s, &mut t.motion_margin_s, &mut t.reading_s, &mut t.stop_s] {
        *x *= 10.0;
    }
    let p = dir.join("session-10x.ron");
    std::fs::write(&p, ron::ser::to_string(&cfg).unwrap()).unwrap();
    p.to_str().unwrap().to_string()
}

/// Starts `pourlab sim-hardware` on free ports and reads the addresses it prints.
fn sim(extra: &[&str]) -> Sim {
    let mut child = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["sim-hardware", "--scale-tcp", "127.0.0.1:0", "--robot-tcp", "127.0.0.1:0", "--time-scale", "10"])
        .args(extra)
        .args(["--for-s", "300"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let (mut scale_tcp, mut scale_pty, mut robot) = (None, None, None);
    for line in lines.by_ref() {
        let line = line.unwrap();
        let url = line.split_whitespace().last().unwrap_or("").to_string();
        if line.starts_with("scale (MT-SICS) on tcp://") {
            scale_tcp = Some(url);
        } else if line.starts_with("scale (MT-SICS) on serial://") {
            scale_pty = Some(url);
        } else if line.starts_with("robot bridge") {
            robot = Some(url);
        } else if line.starts_with("connect:") {
            break;
        }
    }
    Sim { child, scale_tcp: scale_tcp.expect("scale address"), scale_pty, robot: robot.expect("bridge address") }
}

fn pourlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pourlab")).args(args).output().unwrap()
}

/// A session through the MT-SICS driver over a pseudo-terminal and the bridge client over
/// TCP, against `pourlab sim-hardware`, to the end; `check-session` reads what it saved.
#[test]
fn a_session_runs_through_the_real_drivers_against_sim_hardware() {
    let sim = sim(&["--scale-pty", "--faults", &format!("false-zero=0,{SIM_WATCHDOG}")]);
    let scale = sim.scale_pty.clone().expect("a pty path is printed");
    assert!(scale.starts_with("serial:///dev/"), "{scale}");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hw.ron");
    let out_s = out.to_str().unwrap();
    let hw = hardware_config(dir.path());
    let config = scaled_config(dir.path());
    let args = [
        "run",
        "--config",
        &config,
        "--out",
        out_s,
        "--scale",
        &scale,
        "--robot",
        &sim.robot,
        "--speed",
        "10",
        "--auto-accept",
        "--epochs",
        "1",
        "--hardware",
        &hw,
    ];
    let o = pourlab(&args);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("finished: 8 trials"), "{text}");
    let o = pourlab(&["check-session", out_s]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("trials 8"));
}

/// An e-stop on the bridge (here over the TCP scale) stops a headless run for a person, and
/// the resume hint names the devices and the pace to resume with.
#[test]
fn an_estop_stops_a_headless_run_and_names_how_to_resume() {
    let sim = sim(&["--faults", &format!("false-zero=0,estop@2,{SIM_WATCHDOG}")]);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("hw.ron");
    let out_s = out.to_str().unwrap();
    let hw = hardware_config(dir.path());
    let config = scaled_config(dir.path());
    let args = [
        "run",
        "--config",
        &config,
        "--out",
        out_s,
        "--scale",
        &sim.scale_tcp,
        "--robot",
        &sim.robot,
        "--speed",
        "10",
        "--auto-accept",
        "--epochs",
        "1",
        "--hardware",
        &hw,
    ];
    let o = pourlab(&args);
    let (text, err) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(!o.status.success(), "{text}");
    assert!(err.contains("e-stop") && err.contains("a person has to decide"), "{err}");
    let hint = format!(
        "pourlab run --resume {out_s} --scale {} --robot {} --hardware {hw} --speed 10",
        sim.scale_tcp, sim.robot
    );
    assert!(text.contains(&hint), "{text}");
}

/// Device URLs and fault specs are checked before anything starts, by name.
#[test]
fn bad_device_urls_and_fault_specs_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let config = CONFIG.to_string();
    let out = dir.path().join("s.ron");
    let out = out.to_str().unwrap();
    let o = pourlab(&["run", "--config", CONFIG, "--out", out, "--scale", "udp://x:1", "--robot", "tcp://127.0.0.1:9"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("--scale udp://x:1") && err.contains("tcp://HOST:PORT"), "{err}");
    let o = pourlab(&[
        "run",
        "--config",
        &config,
        "--out",
        out,
        "--scale",
        "tcp://127.0.0.1:9",
        "--robot",
        "serial:///dev/ttyS0",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("the robot bridge speaks TCP"), "{err}");
    let o = pourlab(&["run", "--config", CONFIG, "--out", out]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("give --sim") && err.contains("sim-hardware"), "{err}");
    let o = pourlab(&["sim-hardware", "--faults", "estp@1", "--for-s", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("`estp`") && err.contains("did you mean `estop`"), "{err}");
    let hw = dir.path().join("hw.ron");
    std::fs::write(&hw, "(\n limits: (max_sped: ()),\n)").unwrap();
    let o = pourlab(&["sim-hardware", "--hardware", hw.to_str().unwrap(), "--for-s", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("hw.ron:2:") && err.contains("did you mean `max_speed`"), "{err}");
}

/// The operator UIs' front end on the real drivers (against the simulators in-process):
/// the view shows both devices connected and the session running, and the pace stays at
/// real time whatever the operator clicks.
#[test]
fn the_operator_front_end_runs_on_the_real_drivers_with_the_pace_locked() {
    use pourlab::session::config::SessionConfig;
    use pourlab::session::machine::Session;
    use pourlab_hardware::config::HardwareConfig;
    use pourlab_hardware::devices::HardwareDevices;
    use pourlab_hardware::simulators::{Lab, LabOptions};

    let cfg: SessionConfig = ron::from_str(&std::fs::read_to_string(CONFIG).unwrap()).unwrap();
    let lab = Lab::start(&LabOptions::loopback(cfg.clone())).unwrap();
    let devices = HardwareDevices::new(
        &format!("tcp://{}", lab.scale_addr().unwrap()),
        &format!("tcp://{}", lab.robot_addr().unwrap()),
        HardwareConfig::default(),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("gui-hw.ron");
    let mut front =
        pourlab_ui::gui_cmd::live_front_on(Session::new(cfg).unwrap(), Box::new(devices), &out, 1.0).unwrap();
    front.pace_locked = true;
    let t0 = std::time::Instant::now();
    loop {
        assert!(t0.elapsed() < std::time::Duration::from_secs(30), "the devices did not connect");
        front.refresh();
        if let Some(v) = front.view()
            && v.devices.arm.connected
            && v.devices.arm.ready
            && v.devices.scale.device.as_deref().is_some_and(|d| d.contains("SN"))
        {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let links = front.snapshot().unwrap().runner.devices.clone();
    let text = links.to_string();
    assert!(text.contains(&lab.robot_addr().unwrap().to_string()), "the hardware panel names the links: {text}");
    // typed: both links are up, as the drivers published them
    use pourlab_hardware::devices::LinkPhase;
    assert_eq!((links.phase("robot"), links.phase("scale")), (Some(LinkPhase::Up), Some(LinkPhase::Up)), "{text}");
    let before = front.speed;
    front.set_speed(before + 2);
    assert_eq!(front.speed, before, "the pace did not change");
    assert!(front.message.as_deref().unwrap_or("").contains("real time"), "{:?}", front.message);
    front.close();
    lab.stop();
}

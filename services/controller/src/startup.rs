//! What the controller does once, before its loop: wait for the sensing a
//! scheme needs, and build its core on the calibration that fits the
//! scenario.

use anyhow::{bail, Result};
use std::path::Path;
use std::time::Duration;

/// Waits for the first healthy `ads/shape` sample.
pub fn wait_for_sensing(
    node: &iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
    ports: &crate::ports::Ports,
    timeout: Duration,
) -> Result<()> {
    let deadline = std::time::Instant::now() + timeout;
    while std::time::Instant::now() < deadline {
        if let Ok(Some(s)) = ports.shapes.receive() {
            if s.is_healthy() {
                return Ok(());
            }
        }
        if !node::keep_running(node, Duration::from_millis(5)) {
            bail!("terminated while waiting for ads/shape");
        }
    }
    bail!("needs ads/shape, and no healthy sample arrived within {timeout:?}: is the ads service running?")
}

/// The core running `scheme` in the scenario, on its calibration file and
/// the shipped gains.
pub fn core(
    identity: motor_path::Identity,
    scheme: control::Scheme,
    scenario: Option<&Path>,
    calibration: Option<&Path>,
) -> Result<motor_path::ControllerCore> {
    let scenario = setup::Scenario::load(scenario)?;
    let schemes = control::Schemes {
        cal: load_calibration(calibration, &scenario)?,
        gains: setup::gains::shipped_gains()?,
    };
    let running = schemes.build(scheme);
    let period_s = scenario.control_period_s;
    let core =
        motor_path::ControllerCore::new(identity, schemes, running, period_s, node::monotonic_ns());
    Ok(core.with_shape_rate(scenario.ads.rate_hz))
}

/// The calibration file, checked against the scenario's endoscope and tool.
fn load_calibration(
    path: Option<&Path>,
    scenario: &setup::Scenario,
) -> Result<control::Calibration> {
    use setup::CalibrationFile;
    let file = CalibrationFile::load_checked(path, scenario)?;
    let m = &file.made_for;
    tracing::info!(
        file = %path.map_or("data/calibration-sim.toml (shipped)".into(), |p| p.display().to_string()),
        bench = ?m.bench,
        endoscope = ?m.endoscope,
        tool = ?m.tool,
        "calibration loaded"
    );
    Ok(file.calibration)
}

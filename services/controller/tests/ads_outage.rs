//! The angle-detecting system fails under the mixed scheme and comes back:
//! the whole `ads` service killed and restarted, or one module failing on
//! the simulated I2C bus (unplugged, frozen, pegged at full scale, injected
//! with `capstan fault imu`) and healthy again. Each time
//! `controller/status` flags the loss within half a second, the scheme
//! runs on its last estimates (the tube is still) and keeps the tip on the
//! reference, and the ADS is taken back once its modules have warmed up.

use std::time::{Duration, Instant};
use testkit::LiveRig;

/// A live system with the mixed scheme on a still tube, sensing.
fn sensing_rig(tag: &str) -> (LiveRig, Watch) {
    let mut scenario = setup::Scenario::paper();
    scenario.configuration.changes.clear();
    let mut rig = LiveRig::start(
        env!("CARGO_BIN_EXE_controller"),
        tag,
        &scenario.to_commented_toml(),
        &[],
    );
    rig.add("ads", &["--initial-phi-l-deg", "160"]);
    rig.add("change-detector", &[]);
    rig.add("controller", &["--scheme", "mixed"]);
    let mut watch = Watch::open(&rig.domain);
    // Up and sensing, 3 s to settle from rest.
    watch.until(Duration::from_secs(20), |w| w.sensing == Some(true));
    watch.run(Duration::from_secs(3));
    (rig, watch)
}

/// The tip's worst error before, during and after an outage that `lose`
/// starts and `restore` ends, and how long the loss took to be flagged
/// and the ADS to be taken back; each asserted.
fn outage(
    what: &str,
    (rig, watch): (&mut LiveRig, &mut Watch),
    lose: impl FnOnce(&mut LiveRig),
    restore: impl FnOnce(&mut LiveRig),
) {
    watch.worst_mm = 0.0;
    watch.run(Duration::from_secs(3));
    let before_mm = std::mem::take(&mut watch.worst_mm);

    lose(rig);
    let lost = Instant::now();
    watch.until(Duration::from_secs(2), |w| w.sensing == Some(false));
    let flagged_s = lost.elapsed().as_secs_f64();
    watch.run(Duration::from_secs(3));
    let during_mm = std::mem::take(&mut watch.worst_mm);

    restore(rig);
    let restored = Instant::now();
    watch.until(Duration::from_secs(10), |w| w.sensing == Some(true));
    let back_s = restored.elapsed().as_secs_f64();
    watch.run(Duration::from_secs(2));
    let after_mm = watch.worst_mm;

    eprintln!(
        "{what}: tip within {before_mm:.3} mm before, {during_mm:.3} mm during, {after_mm:.3} mm after; \
         loss flagged after {flagged_s:.2} s, ADS taken back after {back_s:.2} s"
    );
    assert!(
        before_mm < 1.0,
        "{what}: tip {before_mm} mm off the reference before the outage"
    );
    assert!(flagged_s < 0.5, "{what}: loss flagged after {flagged_s} s");
    assert!(
        during_mm < 1.0,
        "{what}: tip {during_mm} mm off the reference without the ADS"
    );
    assert!(
        after_mm < 1.0,
        "{what}: tip {after_mm} mm off after the ADS came back"
    );
    assert!(back_s < 5.0, "{what}: taken back after {back_s} s");
}

#[test]
fn an_ads_outage_is_flagged_the_tip_stays_on_track_and_the_new_ads_is_taken_back() {
    let (mut rig, mut watch) = sensing_rig("outage");
    outage(
        "ads killed",
        (&mut rig, &mut watch),
        |rig| rig.kill("ads"),
        |rig| rig.add("ads", &["--initial-phi-l-deg", "160"]),
    );
    rig.stop();
}

#[test]
fn a_module_failing_on_the_bus_is_flagged_the_tip_stays_on_track_and_it_rejoins() {
    let (mut rig, mut watch) = sensing_rig("module");
    let capstan = testkit::sibling_binary(env!("CARGO_BIN_EXE_controller"), "capstan");
    let fault = |rig: &mut LiveRig, kind: &str| {
        let args = ["fault", "imu", "tip", kind, "--domain", &rig.domain];
        testkit::succeed(std::process::Command::new(&capstan).args(args));
    };
    for kind in ["unplugged", "frozen", "saturated"] {
        outage(
            &format!("tip module {kind}"),
            (&mut rig, &mut watch),
            |rig| fault(rig, kind),
            |rig| fault(rig, "healthy"),
        );
    }
    rig.stop();
}

/// What the test sees: the controller's sensing flag and the tip's worst
/// distance from the reference at the same time.
struct Watch {
    sensing: Option<bool>,
    refs: Vec<(u64, [f64; 2])>,
    worst_mm: f64,
    status: Sub<msgs::ControllerStatus>,
    truth: Sub<msgs::Truth>,
    references: Sub<msgs::Reference>,
    _node: iceoryx2::node::Node<iceoryx2::service::ipc::Service>,
}

type Sub<T> = iceoryx2::port::subscriber::Subscriber<iceoryx2::service::ipc::Service, T, ()>;

impl Watch {
    fn open(domain: &str) -> Self {
        let node = node::open_node(&node::Domain::new(domain).unwrap(), "test-observer").unwrap();
        let service = msgs::service::CONTROLLER_STATUS;
        Self {
            sensing: None,
            refs: vec![],
            worst_mm: 0.0,
            status: msgs::subscriber(&node, service).unwrap(),
            truth: msgs::subscriber(&node, msgs::service::TRUTH).unwrap(),
            references: msgs::subscriber(&node, msgs::service::REFERENCE).unwrap(),
            _node: node,
        }
    }

    fn poll(&mut self) {
        while let Ok(Some(s)) = self.status.receive() {
            if s.active == 1 {
                self.sensing = Some(s.sensing == 1);
            }
        }
        while let Ok(Some(r)) = self.references.receive() {
            self.refs.push((r.header.sample_time_ns, r.chi_ref_m));
        }
        while let Ok(Some(t)) = self.truth.receive() {
            let i = self
                .refs
                .partition_point(|r| r.0 <= t.header.sample_time_ns);
            if let Some((_, r)) = i.checked_sub(1).map(|i| self.refs[i]) {
                for (want, got) in r.iter().zip(t.chi_out_m) {
                    self.worst_mm = self.worst_mm.max((want - got).abs() * 1e3);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }

    fn run(&mut self, d: Duration) {
        let start = Instant::now();
        while start.elapsed() < d {
            self.poll();
        }
    }

    fn until(&mut self, limit: Duration, done: impl Fn(&Self) -> bool) {
        let start = Instant::now();
        while !done(self) {
            assert!(start.elapsed() < limit, "not within {limit:?}");
            self.poll();
        }
    }
}

//! The angle-detecting system dies under the mixed scheme and comes back:
//! `controller/status` flags the loss within half a second, the scheme
//! runs on its last estimates (the tube is still) and keeps the tip on
//! the reference, and a restarted `ads` is taken back once its modules
//! have warmed up.

use std::time::{Duration, Instant};
use testkit::LiveRig;

#[test]
fn an_ads_outage_is_flagged_the_tip_stays_on_track_and_the_new_ads_is_taken_back() {
    let mut scenario = eval::Scenario::paper();
    scenario.configuration.changes.clear();
    let mut rig = LiveRig::start(
        env!("CARGO_BIN_EXE_controller"),
        "outage",
        &scenario.to_commented_toml(),
        &[],
    );
    rig.add("ads", &["--initial-phi-l-deg", "160"]);
    rig.add("change-detector", &[]);
    rig.add("controller", &["--scheme", "mixed"]);
    let node = node::open_node(&node::Domain::new(&rig.domain).unwrap(), "test-observer").unwrap();
    let status =
        msgs::subscriber::<msgs::ControllerStatus>(&node, msgs::service::CONTROLLER_STATUS)
            .unwrap();
    let truth = msgs::subscriber::<msgs::Truth>(&node, msgs::service::TRUTH).unwrap();
    let refs = msgs::subscriber::<msgs::Reference>(&node, msgs::service::REFERENCE).unwrap();
    let mut watch = Watch::default();
    // Up and sensing, 3 s to settle from rest, then 3 s of tracking.
    watch.until(&status, &truth, &refs, Duration::from_secs(20), |w| {
        w.sensing == Some(true)
    });
    watch.run(&status, &truth, &refs, Duration::from_secs(3));
    watch.worst_mm = 0.0;
    watch.run(&status, &truth, &refs, Duration::from_secs(3));
    let before_mm = std::mem::take(&mut watch.worst_mm);

    rig.kill("ads");
    let killed = Instant::now();
    watch.until(&status, &truth, &refs, Duration::from_secs(2), |w| {
        w.sensing == Some(false)
    });
    let flagged_s = killed.elapsed().as_secs_f64();
    watch.run(&status, &truth, &refs, Duration::from_secs(3));
    let during_mm = std::mem::take(&mut watch.worst_mm);

    rig.add("ads", &["--initial-phi-l-deg", "160"]);
    let restarted = Instant::now();
    watch.until(&status, &truth, &refs, Duration::from_secs(10), |w| {
        w.sensing == Some(true)
    });
    let back_s = restarted.elapsed().as_secs_f64();
    watch.run(&status, &truth, &refs, Duration::from_secs(2));
    let after_mm = watch.worst_mm;
    rig.stop();

    eprintln!(
        "tip within {before_mm:.3} mm before, {during_mm:.3} mm during, {after_mm:.3} mm after; \
         loss flagged after {flagged_s:.2} s, new ads taken back after {back_s:.2} s"
    );
    assert!(flagged_s < 0.5, "loss flagged after {flagged_s} s");
    assert!(
        during_mm < 1.0,
        "tip {during_mm} mm off the reference without the ADS"
    );
    assert!(
        after_mm < 1.0,
        "tip {after_mm} mm off after the ADS came back"
    );
    assert!(back_s < 5.0, "taken back after {back_s} s");
}

/// What the test sees: the controller's sensing flag and the tip's worst
/// distance from the reference at the same time.
#[derive(Default)]
struct Watch {
    sensing: Option<bool>,
    refs: Vec<(u64, [f64; 2])>,
    worst_mm: f64,
}

type Sub<T> = iceoryx2::port::subscriber::Subscriber<iceoryx2::service::ipc::Service, T, ()>;

impl Watch {
    fn poll(
        &mut self,
        status: &Sub<msgs::ControllerStatus>,
        truth: &Sub<msgs::Truth>,
        refs: &Sub<msgs::Reference>,
    ) {
        while let Ok(Some(s)) = status.receive() {
            if s.active == 1 {
                self.sensing = Some(s.sensing == 1);
            }
        }
        while let Ok(Some(r)) = refs.receive() {
            self.refs.push((r.header.sample_time_ns, r.chi_ref_m));
        }
        while let Ok(Some(t)) = truth.receive() {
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

    fn run(
        &mut self,
        s: &Sub<msgs::ControllerStatus>,
        t: &Sub<msgs::Truth>,
        r: &Sub<msgs::Reference>,
        d: Duration,
    ) {
        let start = Instant::now();
        while start.elapsed() < d {
            self.poll(s, t, r);
        }
    }

    fn until(
        &mut self,
        s: &Sub<msgs::ControllerStatus>,
        t: &Sub<msgs::Truth>,
        r: &Sub<msgs::Reference>,
        limit: Duration,
        done: impl Fn(&Self) -> bool,
    ) {
        let start = Instant::now();
        while !done(self) {
            assert!(start.elapsed() < limit, "not within {limit:?}");
            self.poll(s, t, r);
        }
    }
}

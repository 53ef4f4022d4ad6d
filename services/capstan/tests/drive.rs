//! `capstan drive --csv` as a source of the system's reference at runtime:
//! it takes the reference process's lease from the generator without a
//! jump, leads with the trajectory (its samples named as the leader's),
//! holds its end, and gives the lease back, the generator fading in.

use std::process::Command;
use std::time::{Duration, Instant};
use testkit::{LiveRig, Start};

const CAPSTAN: &str = env!("CARGO_BIN_EXE_capstan");

#[test]
fn a_csv_source_takes_the_reference_over_and_hands_it_back_without_a_jump() {
    let rig = LiveRig::system(CAPSTAN, "drive", None, &[Start::new("reference", &[])]);
    let csv = rig.dir.join("ramp.csv");
    // From 2 mm to 6 mm on DOF 1 in 2 s (2 mm/s), DOF 2 at 3 mm.
    std::fs::write(
        &csv,
        "time_s,chi_ref_dof1_mm,chi_ref_dof2_mm\n0,2,3\n2,6,3\n",
    )
    .unwrap();
    let node = node::open_node(&node::Domain::new(&rig.domain).unwrap(), "test-observer").unwrap();
    let references = msgs::subscriber::<msgs::Reference>(&node, msgs::service::REFERENCE).unwrap();
    let mut drive = Command::new(CAPSTAN)
        .args(["drive", "--csv"])
        .arg(&csv)
        .args(["--domain", &rig.domain])
        .spawn()
        .unwrap();
    let csv_id = msgs::InstanceName::parse("csv").unwrap().id();
    let mut seen: Vec<msgs::Reference> = vec![];
    let start = Instant::now();
    let status = loop {
        while let Ok(Some(r)) = references.receive() {
            seen.push(*r);
        }
        if let Some(status) = drive.try_wait().unwrap() {
            break status;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "drive ran on");
        std::thread::sleep(Duration::from_millis(5));
    };
    assert!(status.success(), "{status}");
    // The generator's fade back, watched.
    let until = Instant::now() + Duration::from_secs(2);
    while Instant::now() < until {
        while let Ok(Some(r)) = references.receive() {
            seen.push(*r);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let led: Vec<&msgs::Reference> = seen.iter().filter(|r| r.leader_id == csv_id).collect();
    assert!(led.len() > 1500, "{} samples led by the CSV", led.len());
    // Its end held: the trajectory's last row.
    let end = led.last().unwrap().chi_ref_m;
    assert!(
        (end[0] - 6e-3).abs() < 1e-9 && (end[1] - 3e-3).abs() < 1e-9,
        "{end:?}"
    );
    let after = seen.iter().rposition(|r| r.leader_id == csv_id).unwrap();
    assert!(
        seen[after + 1..].iter().all(|r| r.leader_id == 0),
        "given back"
    );
    // Taken over and handed back without a jump (the trajectory starts 2 mm
    // from where the generator stood): 1 ms apart, the trajectory's 2 mm/s
    // and the fades' rates make a few um; a source's cycle late by a few ms
    // (a busy machine) steps its position on by that much more.
    let step = seen
        .windows(2)
        .flat_map(|w| (0..2).map(move |d| (w[1].chi_ref_m[d] - w[0].chi_ref_m[d]).abs()))
        .fold(0.0, f64::max);
    assert!(step < 50e-6, "a step of {} um", step * 1e6);
    rig.stop();
}

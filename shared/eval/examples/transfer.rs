use eval::calibrate::calibrate;
use plant::*;
fn main() {
    let ads = AdsParams::default();
    let base = calibrate(
        EndoscopeKind::Gastroscope,
        Tool::BiopsyForceps,
        160.0,
        180.0,
        ads,
        1,
    )
    .unwrap();
    for deg in [45.0_f64, 90.0, 120.0, 160.0, 180.0, 250.0] {
        let c = calibrate(
            EndoscopeKind::Gastroscope,
            Tool::BiopsyForceps,
            deg,
            180.0,
            ads,
            1,
        )
        .unwrap();
        let id = c.dofs[0].feedforward;
        let tr = base.transfer(
            0,
            base.dofs[0].adaptive_start,
            base.adaptive_phi_l_rad,
            deg.to_radians(),
        );
        println!("{deg:5}: identified c={:.3} h={:.3}mm dead={:.2} off={:.3}mm | static c={:.3} h={:.3}mm dead={:.2} off={:.3}mm",
            id.c, id.half_gap_m()*1e3, id.dead_fraction(), id.offset_m*1e3, tr.c, tr.half_gap_m()*1e3, tr.dead_fraction(), tr.offset_m*1e3);
    }
}

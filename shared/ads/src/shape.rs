//! Orientations to shape, and back (the simulator's forward model).

use nalgebra::{UnitQuaternion, Vector3};

/// The tip's orientation for base orientation `base` (module 2) and the
/// bending angles.
pub fn tip_orientation(base: &UnitQuaternion<f64>, theta_rad: [f64; 2]) -> UnitQuaternion<f64> {
    base * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), theta_rad[0])
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta_rad[1])
}

/// The bending angles from the base (module 2) and tip (module 1)
/// orientations: the exact inverse of [`tip_orientation`] for both angles
/// anywhere in (-180, 180] deg. The whole relative rotation is used, not
/// only the tip's axis, whose direction alone cannot tell `theta[1]` past
/// 90 deg from its mirror (the reference bends each DOF to 114 deg).
pub fn bending_angles_rad(base: &UnitQuaternion<f64>, tip: &UnitQuaternion<f64>) -> [f64; 2] {
    let r = (base.inverse() * tip).to_rotation_matrix();
    // Ry(a) Rz(b) keeps z in the x-z plane: its image is (sin a, 0, cos a).
    let z = r * Vector3::z();
    let a = z.x.atan2(z.z);
    // What is left after undoing Ry(a) is Rz(b): its image of x is (cos b, sin b, 0).
    let x = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -a) * (r * Vector3::x());
    [a, x.y.atan2(x.x)]
}

/// The signed turning about the world's vertical from `proximal` to
/// `distal`, wrapped to (-pi, pi].
fn net_turn_rad(proximal: &UnitQuaternion<f64>, distal: &UnitQuaternion<f64>) -> f64 {
    let heading = |q: &UnitQuaternion<f64>| {
        let x = q * Vector3::x();
        x.y.atan2(x.x)
    };
    wrap(heading(distal) - heading(proximal))
}

fn wrap(a: f64) -> f64 {
    let two_pi = std::f64::consts::TAU;
    let w = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + two_pi
    } else {
        w
    }
}

/// `angle_rad` moved by whole turns to lie nearest `near_rad`: one step of
/// unwrapping a sequence of angles whose steps are under half a turn. Whole
/// turns only, so an angle that needs none stays bit-exact.
pub fn nearest_turn_rad(angle_rad: f64, near_rad: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    angle_rad + ((near_rad - angle_rad) / tau).round() * tau
}

/// Follows `Phi_L` between two modules through full turns: each sample's
/// net turn is wrapped, and placed the whole turns nearest the last value
/// (the change between samples must be under half a turn: at 100 Hz,
/// 18000 deg/s).
#[derive(Debug, Clone, Default)]
pub struct PhiUnwrapper {
    unwrapped: f64,
}

impl PhiUnwrapper {
    /// Starts at `initial_rad` (the configuration known at start, e.g.
    /// from calibration), which fixes the whole turns the wrapped angle
    /// cannot tell.
    pub fn starting_at(initial_rad: f64) -> Self {
        Self {
            unwrapped: initial_rad,
        }
    }

    /// `Phi_L` from module 3 (`proximal`) to module 2 (`distal`).
    pub fn update(&mut self, proximal: &UnitQuaternion<f64>, distal: &UnitQuaternion<f64>) -> f64 {
        self.unwrapped = nearest_turn_rad(net_turn_rad(proximal, distal), self.unwrapped);
        self.unwrapped
    }
}

/// The accumulated bend angle along a chain of modules (proximal first):
/// the sum of the angles between consecutive tangents, each in [0, pi].
/// With modules close enough that no segment turns half a circle, this is
/// `Phi_L` of any shape, S-shapes included, which the net angle between the
/// end modules underestimates.
pub fn accumulated_angle_rad(chain: &[UnitQuaternion<f64>]) -> f64 {
    chain
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0] * Vector3::x(), w[1] * Vector3::x());
            a.dot(&b).clamp(-1.0, 1.0).acos()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heading(rad: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rad)
    }

    #[test]
    fn bending_angles_invert_the_forward_model() {
        for base_heading in [0.0, 1.0, -2.5] {
            let base = heading(base_heading);
            for a_deg in [-170.0, -60.0, 0.0, 45.0, 114.0, 170.0] {
                for b_deg in [-150.0, -95.0, -10.0, 0.0, 30.0, 80.0, 114.0, 170.0] {
                    let theta = [f64::to_radians(a_deg), f64::to_radians(b_deg)];
                    let back = bending_angles_rad(&base, &tip_orientation(&base, theta));
                    for d in 0..2 {
                        assert!((back[d] - theta[d]).abs() < 1e-9, "{theta:?} -> {back:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn phi_l_is_followed_through_450_degrees_and_back() {
        let proximal = heading(0.3);
        let mut u = PhiUnwrapper::starting_at(160f64.to_radians());
        // 160 -> 450 -> 45 deg at 100 Hz, 200 deg/s.
        let path: Vec<f64> = (0..=145)
            .map(|k| 160.0 + 2.0 * f64::from(k))
            .chain((0..=202).map(|k| 450.0 - 2.0 * f64::from(k)))
            .collect();
        for phi_deg in path {
            let distal = proximal * heading(phi_deg.to_radians());
            let got = u.update(&proximal, &distal).to_degrees();
            assert!((got - phi_deg).abs() < 1e-9, "{got} for {phi_deg}");
        }
    }

    #[test]
    fn the_start_value_fixes_the_whole_turns() {
        let proximal = heading(0.0);
        let distal = heading(450f64.to_radians());
        let mut u = PhiUnwrapper::starting_at(440f64.to_radians());
        assert!((u.update(&proximal, &distal).to_degrees() - 450.0).abs() < 1e-9);
    }

    #[test]
    fn more_modules_see_an_s_shape_the_end_modules_miss() {
        // +90 then -90 deg: the ends point the same way.
        let chain = [
            heading(0.0),
            heading(std::f64::consts::FRAC_PI_2),
            heading(0.0),
        ];
        assert!((accumulated_angle_rad(&chain) - std::f64::consts::PI).abs() < 1e-12);
        let net = net_turn_rad(&chain[0], &chain[2]);
        assert!(net.abs() < 1e-12, "the net angle is {net}");
    }
}

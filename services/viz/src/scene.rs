//! The 3D scene: the insertion tube's centre line from `Phi_L`, the
//! bending section from the ADS's bending angles, and the reference's
//! bending section as a ghost, in metres, as a Foxglove `SceneUpdate`.
//! Pure geometry; the shell feeds it the newest samples.

use foxglove::messages::{
    line_primitive, Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TextPrimitive, Timestamp, Vector3,
};
use msgs::DOFS;
use setup::endoscope::EndoscopeKind;

/// The frame every entity is drawn in: the tube's proximal end at the
/// origin, heading along +x, its loops lying in the x-y plane.
pub const FRAME: &str = "endoscope";

type V3 = [f64; 3];

/// What the scene is drawn at: the tube's length is the model's own; its
/// diameter and the bending section's length are representative of the
/// kind (adult gastroscopes are about 9-10 mm across, colonoscopes 12-13
/// mm, and both bend over roughly their last 0.1 m; manufacturers' data
/// sheets, e.g. Olympus GIF-H190 and CF-H190). No model uses them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dimensions {
    pub length_m: f64,
    pub diameter_m: f64,
    pub bending_length_m: f64,
}

impl Dimensions {
    pub fn of(kind: EndoscopeKind) -> Self {
        let diameter_m = match kind {
            EndoscopeKind::Gastroscope => 9.8e-3,
            EndoscopeKind::Colonoscope => 12.8e-3,
        };
        Self {
            length_m: kind.length_m(),
            diameter_m,
            bending_length_m: 0.1,
        }
    }
}

/// A point on a curve and the directions there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub origin: V3,
    pub tangent: V3,
    /// Toward where the curve turns (any perpendicular on a straight one).
    pub normal: V3,
}

/// Points along the insertion tube and the frame at its distal end. The
/// tube is a helix whose curvature integrates to `phi_l_rad` over its
/// length (the quantity the ADS measures), wound with a gap of one
/// diameter between its loops, so any `Phi_L` draws without the tube
/// passing through itself.
pub fn tube(phi_l_rad: f64, dims: &Dimensions, points: usize) -> (Vec<V3>, Frame) {
    let length = dims.length_m;
    let kappa = phi_l_rad.abs() / length;
    let n = points.max(2);
    let at = |i: usize| length * i as f64 / (n - 1) as f64;
    if kappa < 1e-9 {
        let line = (0..n).map(|i| [at(i), 0.0, 0.0]).collect();
        let end = Frame {
            origin: [length, 0.0, 0.0],
            tangent: [1.0, 0.0, 0.0],
            normal: [0.0, 1.0, 0.0],
        };
        return (line, end);
    }
    // Rise per radian of the helix: two diameters per turn.
    let mut c = 2.0 * dims.diameter_m / std::f64::consts::TAU;
    if 4.0 * kappa * kappa * c * c > 1.0 {
        c = 0.5 / kappa;
    }
    // The loose root of kappa = R / (R^2 + c^2).
    let r = (1.0 + (1.0 - 4.0 * kappa * kappa * c * c).sqrt()) / (2.0 * kappa);
    let omega = 1.0 / (r * r + c * c).sqrt();
    let point = |s: f64| {
        let a = omega * s;
        [r * a.sin(), r * (1.0 - a.cos()), c * a]
    };
    let a = omega * length;
    let end = Frame {
        origin: point(length),
        tangent: [r * omega * a.cos(), r * omega * a.sin(), c * omega],
        normal: [-a.sin(), a.cos(), 0.0],
    };
    ((0..n).map(|i| point(at(i))).collect(), end)
}

/// Points along a bending section of `length_m` that starts at `base` and
/// bends by `theta_rad` per DOF (0 toward the world's up as seen from the
/// tube's end, 1 to its side), each a constant-curvature arc as the
/// models take it.
pub fn bending_section(
    base: &Frame,
    theta_rad: [f64; DOFS],
    length_m: f64,
    points: usize,
) -> Vec<V3> {
    let t = normalize(base.tangent);
    let up = perpendicular_up(t, base.normal);
    let side = cross(t, up);
    let theta = theta_rad[0].hypot(theta_rad[1]);
    let dir = if theta > 1e-12 {
        add(
            scale(up, theta_rad[0] / theta),
            scale(side, theta_rad[1] / theta),
        )
    } else {
        up
    };
    let n = points.max(2);
    (0..n)
        .map(|i| {
            let s = length_m * i as f64 / (n - 1) as f64;
            let (along, across) = if theta > 1e-12 {
                let a = theta * s / length_m;
                (
                    length_m * a.sin() / theta,
                    length_m * (1.0 - a.cos()) / theta,
                )
            } else {
                (s, 0.0)
            };
            add(base.origin, add(scale(t, along), scale(dir, across)))
        })
        .collect()
}

/// The world's up made perpendicular to `t` (or `fallback`, when `t` is up).
fn perpendicular_up(t: V3, fallback: V3) -> V3 {
    let z = [0.0, 0.0, 1.0];
    let up = add(z, scale(t, -dot(z, t)));
    if dot(up, up) > 1e-12 {
        normalize(up)
    } else {
        normalize(fallback)
    }
}

/// What one scene shows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneInput {
    pub timestamp: Timestamp,
    pub phi_l_rad: f64,
    /// The ADS's bending angles (`None`: no healthy sample: not drawn).
    pub theta_rad: Option<[f64; DOFS]>,
    /// The bending the reference asks for (`None`: no reference yet).
    pub reference_theta_rad: Option<[f64; DOFS]>,
}

const TUBE_POINTS: usize = 240;
const BENDING_POINTS: usize = 24;

/// The scene of `input`, every entity replacing the last of its id.
pub fn scene(input: &SceneInput, dims: &Dimensions) -> SceneUpdate {
    let (line, end) = tube(input.phi_l_rad, dims, TUBE_POINTS);
    let grey = color(0.55, 0.55, 0.6, 1.0);
    let mut entities = vec![entity(
        "tube",
        input.timestamp,
        vec![strip(&line, dims.diameter_m, grey)],
        vec![],
        vec![label(
            [0.0, 0.0, 3.0 * dims.diameter_m],
            format!("Phi_L {:.0} deg", input.phi_l_rad.to_degrees()),
        )],
    )];
    let bent = |theta| bending_section(&end, theta, dims.bending_length_m, BENDING_POINTS);
    if let Some(theta) = input.theta_rad {
        let points = bent(theta);
        let blue = color(0.2, 0.45, 0.9, 1.0);
        let tip = sphere(points[points.len() - 1], dims.diameter_m * 1.1, blue);
        let lines = vec![strip(&points, dims.diameter_m, blue)];
        entities.push(entity("bending", input.timestamp, lines, vec![tip], vec![]));
    }
    if let Some(theta) = input.reference_theta_rad {
        let points = bent(theta);
        let ghost = color(0.2, 0.85, 0.4, 0.35);
        let tip = sphere(points[points.len() - 1], dims.diameter_m * 1.1, ghost);
        let lines = vec![strip(&points, dims.diameter_m * 0.9, ghost)];
        entities.push(entity(
            "reference",
            input.timestamp,
            lines,
            vec![tip],
            vec![],
        ));
    }
    SceneUpdate {
        deletions: vec![],
        entities,
    }
}

fn entity(
    id: &str,
    timestamp: Timestamp,
    lines: Vec<LinePrimitive>,
    spheres: Vec<SpherePrimitive>,
    texts: Vec<TextPrimitive>,
) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp),
        frame_id: FRAME.into(),
        id: id.into(),
        lines,
        spheres,
        texts,
        ..Default::default()
    }
}

fn strip(points: &[V3], thickness_m: f64, color: Color) -> LinePrimitive {
    LinePrimitive {
        r#type: line_primitive::Type::LineStrip as i32,
        pose: Some(pose_at([0.0; 3])),
        thickness: thickness_m,
        scale_invariant: false,
        points: points
            .iter()
            .map(|p| Point3 {
                x: p[0],
                y: p[1],
                z: p[2],
            })
            .collect(),
        color: Some(color),
        ..Default::default()
    }
}

fn sphere(at: V3, size_m: f64, color: Color) -> SpherePrimitive {
    SpherePrimitive {
        pose: Some(pose_at(at)),
        size: Some(Vector3 {
            x: size_m,
            y: size_m,
            z: size_m,
        }),
        color: Some(color),
    }
}

fn label(at: V3, text: String) -> TextPrimitive {
    TextPrimitive {
        pose: Some(pose_at(at)),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: Some(color(1.0, 1.0, 1.0, 1.0)),
        text,
    }
}

/// At `at`, unrotated.
fn pose_at(at: V3) -> Pose {
    Pose {
        position: Some(Vector3 {
            x: at[0],
            y: at[1],
            z: at[2],
        }),
        orientation: Some(unit_quaternion()),
    }
}

fn unit_quaternion() -> Quaternion {
    Quaternion {
        x: 0.0,
        y: 0.0,
        z: 0.0,
        w: 1.0,
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Color {
    Color { r, g, b, a }
}

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn scale(a: V3, k: f64) -> V3 {
    [a[0] * k, a[1] * k, a[2] * k]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn normalize(a: V3) -> V3 {
    scale(a, 1.0 / dot(a, a).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dims() -> Dimensions {
        Dimensions::of(EndoscopeKind::Gastroscope)
    }

    fn length(points: &[V3]) -> f64 {
        points
            .windows(2)
            .map(|w| dot(add(w[1], scale(w[0], -1.0)), add(w[1], scale(w[0], -1.0))).sqrt())
            .sum()
    }

    /// The angle the tangent turns through along the curve, summed.
    fn turning(points: &[V3]) -> f64 {
        let steps: Vec<V3> = points
            .windows(2)
            .map(|w| normalize(add(w[1], scale(w[0], -1.0))))
            .collect();
        steps
            .windows(2)
            .map(|w| dot(w[0], w[1]).clamp(-1.0, 1.0).acos())
            .sum()
    }

    #[test]
    fn the_tube_keeps_its_length_and_turns_through_phi_l() {
        for phi_l_deg in [0.0f64, 45.0, 180.0, 360.0, 540.0, 900.0] {
            let (points, end) = tube(phi_l_deg.to_radians(), &dims(), 4000);
            assert!(
                (length(&points) - 1.0).abs() < 1e-4,
                "{phi_l_deg}: length {}",
                length(&points)
            );
            let turned = turning(&points).to_degrees();
            assert!(
                (turned - phi_l_deg).abs() < 0.5,
                "{phi_l_deg}: turned {turned}"
            );
            assert!(points[points.len() - 1]
                .iter()
                .zip(end.origin)
                .all(|(a, b)| (a - b).abs() < 1e-9));
            assert!((dot(end.tangent, end.tangent) - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn the_loops_of_a_coiled_tube_lie_a_diameter_apart() {
        let d = dims();
        let (points, _) = tube(720f64.to_radians(), &d, 2000);
        // The same point of the next loop: one turn further on.
        let rise = points[points.len() - 1][2] / 2.0;
        assert!(rise >= 2.0 * d.diameter_m * 0.99, "rise per turn {rise}");
    }

    #[test]
    fn the_bending_section_bends_by_theta_toward_its_dof() {
        let base = Frame {
            origin: [1.0, 0.0, 0.0],
            tangent: [1.0, 0.0, 0.0],
            normal: [0.0, 1.0, 0.0],
        };
        let points = bending_section(&base, [0.5, 0.0], 0.1, 200);
        assert!((length(&points) - 0.1).abs() < 1e-5);
        // Chords turn through all but one step of the arc.
        assert!((turning(&points) - 0.5 * 198.0 / 199.0).abs() < 1e-9);
        let tip = points[points.len() - 1];
        // DOF 0 bends up (+z), DOF 1 sideways, and none leaves it straight.
        assert!(tip[2] > 0.0 && tip[1].abs() < 1e-12);
        let side = bending_section(&base, [0.0, -0.5], 0.1, 200);
        assert!(side[199][1].abs() > 0.0 && side[199][2].abs() < 1e-12);
        let straight = bending_section(&base, [0.0, 0.0], 0.1, 3);
        assert_eq!(straight[2], [1.1, 0.0, 0.0]);
    }

    #[test]
    fn a_scene_draws_what_it_knows() {
        let mut input = SceneInput {
            timestamp: Timestamp::new(1, 0),
            phi_l_rad: 1.0,
            theta_rad: None,
            reference_theta_rad: None,
        };
        assert_eq!(scene(&input, &dims()).entities.len(), 1);
        input.theta_rad = Some([0.1, 0.2]);
        input.reference_theta_rad = Some([0.1, 0.3]);
        let ids: Vec<_> = scene(&input, &dims())
            .entities
            .into_iter()
            .map(|e| e.id)
            .collect();
        assert_eq!(ids, ["tube", "bending", "reference"]);
    }
}

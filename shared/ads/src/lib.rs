//! The angle-detecting system's pure core. The geometry: the insertion
//! tube lies on a horizontal board (world z up), each module's x axis runs
//! along the tube toward the tip. Module 3 sits at the proximal end of the
//! insertion section, module 2 at its distal end (the base of the bending
//! section), module 1 at the tip. The bending section's two DOFs are a
//! rotation about module 2's y axis (`theta[0]`) then about the rotated z
//! axis (`theta[1]`); `Phi_L` is the turning of the tube from module 3 to
//! module 2, unwrapped through full turns, or the sum of the angles between
//! consecutive tangents when more modules lie along the tube (S-shapes).

pub mod calibration;
pub mod fusion;
pub mod learnt;
pub mod pipeline;
pub mod shape;

pub use calibration::{CalibrationError, ModuleCalibration};
pub use shape::{
    accumulated_angle_rad, bending_angles_rad, nearest_turn_rad, tip_orientation, PhiUnwrapper,
};

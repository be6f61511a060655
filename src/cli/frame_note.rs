//! A hint when a pose file and its ground truth seem to be in different frames:
//! KITTI's poses.txt is in camera 0's frame (forward = z), halflow's odometry in
//! the Velodyne frame (forward = x) unless --calib is given, and comparing the
//! two gives a t_err in the hundreds of percent with no other clue.

use halflow::odometry::{relative_to_first, Rigid};

/// The axis a trajectory's end lies along, if it has moved at least a metre
/// and mostly along one axis.
fn travel_axis(end: &Rigid) -> Option<usize> {
    let t = end.translation;
    let norm = end.translation_norm();
    let axis = (0..3).max_by(|&i, &j| t[i].abs().total_cmp(&t[j].abs()))?;
    (norm >= 1.0 && t[axis].abs() >= 0.8 * norm).then_some(axis)
}

/// The end of `poses[..n]` seen from its first pose: a ground truth need not
/// start at the identity (the estimate does), and its absolute end would then
/// point along whatever axis its first pose faces.
fn relative_end(poses: &[Rigid], n: usize) -> Option<Rigid> {
    relative_to_first(&poses[..n.min(poses.len())]).last().copied()
}

/// A note when the ground truth and the estimate travel along different axes
/// over the poses they share; `hint` says what to try.
pub(super) fn frame_mismatch_note(gt: &[Rigid], est: &[Rigid], hint: &str) -> Option<String> {
    let n = gt.len().min(est.len());
    let g = travel_axis(&relative_end(gt, n)?)?;
    let o = travel_axis(&relative_end(est, n)?)?;
    if g == o {
        return None;
    }
    let name = ["x", "y", "z"];
    Some(format!("the ground truth travels along {}, these poses along {}: different frames? ({hint})", name[g], name[o]))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(n: usize, axis: usize, start: Rigid) -> Vec<Rigid> {
        (0..n)
            .map(|i| {
                let mut t = [0.0; 3];
                t[axis] = i as f64;
                start.compose(&Rigid::translation(t))
            })
            .collect()
    }

    #[test]
    fn different_axes_get_a_note() {
        let note = frame_mismatch_note(&straight(5, 2, Rigid::identity()), &straight(5, 0, Rigid::identity()), "try X");
        assert_eq!(note.as_deref(), Some("the ground truth travels along z, these poses along x: different frames? (try X)"));
    }

    #[test]
    fn a_ground_truth_that_starts_turned_and_elsewhere_is_judged_by_its_motion() {
        // Forward along x, but the first pose faces +y (90 deg about z) 100 m away:
        // the absolute end lies along y, the motion along x, as the estimate's.
        let start = Rigid::translation([30.0, 100.0, 5.0]).compose(&Rigid::rot_z(std::f64::consts::FRAC_PI_2));
        let gt = straight(5, 0, start);
        assert!(gt[4].translation[1] > 100.0, "the test's ground truth should end along y: {:?}", gt[4]);
        assert_eq!(frame_mismatch_note(&gt, &straight(5, 0, Rigid::identity()), "try X"), None);
    }

    #[test]
    fn short_or_still_trajectories_get_no_note() {
        let still = vec![Rigid::identity(); 5];
        assert_eq!(frame_mismatch_note(&still, &straight(5, 0, Rigid::identity()), ""), None);
        assert_eq!(frame_mismatch_note(&straight(1, 2, Rigid::identity()), &straight(1, 0, Rigid::identity()), ""), None);
        assert_eq!(frame_mismatch_note(&[], &[], ""), None);
        // Only the shared prefix counts: a longer ground truth's later turn is not compared.
        let mut gt = straight(5, 0, Rigid::identity());
        gt.extend(straight(50, 1, gt[4]));
        assert_eq!(frame_mismatch_note(&gt, &straight(5, 0, Rigid::identity()), ""), None);
    }
}

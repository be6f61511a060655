//! Coordinate frames of point clouds and flow vectors.
//!
//! The network works in its own frame (x left, y up, z forward); a KITTI
//! Velodyne scan is x forward, y left, z up. NETWORK.md (input preparation,
//! step 3): `(x, y, z)_net = (y, z, x)_velo`, a rotation (no reflection), so
//! the same map applies to points and to flow vectors.

/// The frame a cloud or a flow field is expressed in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// KITTI Velodyne: x forward, y left, z up.
    Velodyne,
    /// Network frame: x left, y up, z forward.
    Net,
}

impl Frame {
    /// The name `--frame` takes: `velodyne` or `net`.
    pub fn name(self) -> &'static str {
        match self {
            Frame::Velodyne => "velodyne",
            Frame::Net => "net",
        }
    }

    /// Expresses the vector `v` (point or flow) given in `self` in `target`.
    pub fn convert(self, target: Frame, v: [f32; 3]) -> [f32; 3] {
        match (self, target) {
            (Frame::Velodyne, Frame::Net) => velo_to_net(v),
            (Frame::Net, Frame::Velodyne) => net_to_velo(v),
            _ => v,
        }
    }

    /// [`Frame::convert`] over a slice, in place.
    pub fn convert_all(self, target: Frame, vs: &mut [[f32; 3]]) {
        if self != target {
            for v in vs.iter_mut() {
                *v = self.convert(target, *v);
            }
        }
    }
}

/// Velodyne `(x, y, z)` to network `(y, z, x)`.
pub fn velo_to_net([x, y, z]: [f32; 3]) -> [f32; 3] {
    [y, z, x]
}

/// Network `(x, y, z)` back to Velodyne `(z, x, y)`: the inverse of [`velo_to_net`].
pub fn net_to_velo([x, y, z]: [f32; 3]) -> [f32; 3] {
    [z, x, y]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_axes() {
        let forward_velo = [1.0, 0.0, 0.0];
        assert_eq!(velo_to_net(forward_velo), [0.0, 0.0, 1.0]); // forward is net z
        assert_eq!(velo_to_net([0.0, 0.0, 1.0]), [0.0, 1.0, 0.0]); // up is net y
        let v = [1.5, -2.0, 3.25];
        assert_eq!(net_to_velo(velo_to_net(v)), v);
        let mut vs = vec![v, [4.0, 5.0, 6.0]];
        Frame::Velodyne.convert_all(Frame::Net, &mut vs);
        assert_eq!(vs[1], [5.0, 6.0, 4.0]);
        Frame::Net.convert_all(Frame::Velodyne, &mut vs);
        assert_eq!(vs[0], v);
    }
}

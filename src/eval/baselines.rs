//! Trivial predictors scored on the same points as the network, to put its numbers in
//! scale: what "no motion" and "one rigid shift" already achieve.

/// A predictor that needs no network.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Baseline {
    /// Zero flow everywhere: its EPE3D is the ground-truth flow's magnitude.
    Zero,
    /// One constant translation, the mean ground-truth flow of the scored points (an
    /// oracle: it knows the ground truth's mean). On ego-motion ground truth it misses
    /// only the rotation's share of the flow.
    MeanTranslation,
}

impl Baseline {
    /// Every baseline, in table order.
    pub const ALL: [Baseline; 2] = [Baseline::Zero, Baseline::MeanTranslation];

    /// Row label in tables.
    pub fn label(self) -> &'static str {
        match self {
            Baseline::Zero => "baseline: zero flow",
            Baseline::MeanTranslation => "baseline: mean GT translation",
        }
    }

    /// Key in JSON.
    pub fn key(self) -> &'static str {
        match self {
            Baseline::Zero => "zero",
            Baseline::MeanTranslation => "mean_gt_translation",
        }
    }

    /// The prediction for points whose ground-truth flow is `gt`.
    pub fn predict(self, gt: &[[f32; 3]]) -> Vec<[f32; 3]> {
        let constant = match self {
            Baseline::Zero => [0.0; 3],
            Baseline::MeanTranslation => {
                let mut sum = [0f64; 3];
                for f in gt {
                    (0..3).for_each(|k| sum[k] += f[k] as f64);
                }
                sum.map(|s| (s / gt.len().max(1) as f64) as f32)
            }
        };
        vec![constant; gt.len()]
    }
}

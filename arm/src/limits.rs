//! Joint limits from the model, which a configuration may tighten but never loosen.

use crate::error::{Error, Result};
use vcc_core::robot::{Chain, JOINTS};

/// Per-joint limits (rad, rad/s, N m; or m, m/s, N for a prismatic joint).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimitSet {
    /// Lower position bounds.
    pub position_min: [f64; JOINTS],
    /// Upper position bounds.
    pub position_max: [f64; JOINTS],
    /// Speed bounds `|qdot_i|`.
    pub velocity: [f64; JOINTS],
    /// Effort bounds `|tau_i|`.
    pub torque: [f64; JOINTS],
}

impl JointLimitSet {
    /// The model's own limits.
    pub fn of_model(chain: &Chain) -> Self {
        let p = chain.position_limits();
        let l = chain.limits();
        let arr = |v: &vcc_core::Vec6| {
            let mut a = [0.0; JOINTS];
            a.copy_from_slice(v.as_slice());
            a
        };
        Self {
            position_min: arr(&p.min),
            position_max: arr(&p.max),
            velocity: arr(&l.speed),
            torque: arr(&l.torque),
        }
    }

    /// Checks that `config` only tightens `self` (the model's limits): every speed and torque
    /// bound at most the model's, every position range inside the model's. Errors name the
    /// first offending entry, e.g. `limits.torque[3]`.
    pub fn check_tightens(&self, config: &JointLimitSet) -> Result<()> {
        for j in 0..JOINTS {
            let checks = [
                (
                    "velocity",
                    config.velocity[j] <= self.velocity[j],
                    config.velocity[j],
                    self.velocity[j],
                ),
                (
                    "torque",
                    config.torque[j] <= self.torque[j],
                    config.torque[j],
                    self.torque[j],
                ),
                (
                    "position_min",
                    config.position_min[j] >= self.position_min[j],
                    config.position_min[j],
                    self.position_min[j],
                ),
                (
                    "position_max",
                    config.position_max[j] <= self.position_max[j],
                    config.position_max[j],
                    self.position_max[j],
                ),
            ];
            for (name, ok, got, model) in checks {
                if !ok {
                    return Err(Error::invalid(
                        format!("limits.{name}[{j}]"),
                        format!(
                            "{got} loosens the arm model's limit {model}: a configuration may only tighten it"
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// The tighter of the two, entry by entry (for defaults that were not chosen for this arm).
    pub fn tightest(&self, other: &JointLimitSet) -> JointLimitSet {
        let mut out = *self;
        for j in 0..JOINTS {
            out.velocity[j] = self.velocity[j].min(other.velocity[j]);
            out.torque[j] = self.torque[j].min(other.torque[j]);
            out.position_min[j] = self.position_min[j].max(other.position_min[j]);
            out.position_max[j] = self.position_max[j].min(other.position_max[j]);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ur5_model_limits_and_tightening() {
        let m = JointLimitSet::of_model(&Chain::ur5());
        assert_eq!(m.torque, [150.0, 150.0, 150.0, 28.0, 28.0, 28.0]);
        assert_eq!(m.position_max, vcc_core::robot::ur5::POSITION_MAX);
        let mut c = m;
        c.velocity[2] = 1.0;
        c.position_min[0] = -1.0;
        m.check_tightens(&c).unwrap();
        c.torque[3] = 30.0;
        let e = m.check_tightens(&c).unwrap_err().to_string();
        assert!(e.contains("limits.torque[3]"), "{e}");
        let t = m.tightest(&c);
        assert_eq!(t.torque[3], 28.0);
        assert_eq!(t.velocity[2], 1.0);
        assert_eq!(t.position_min[0], -1.0);
    }
}

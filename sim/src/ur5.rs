//! The simulated UR5 (docs/method.md §7, §8): the *true* arm, its rigid-body plant integrated with RK4,
//! an inner joint-velocity loop for velocity-controlled operation, and the placement of its base
//! in the rig's frame 0.
//!
//! **True arm.** The controller's nominal model is [`Chain::ur5`] (docs/method.md §8: no payload, no
//! friction). The plant differs ([`PlantParams::default`]): every link 20 % heavier (all ten
//! inertial parameters of each link times 1.2: the same bodies, 20 % denser), a 1 kg payload at
//! the flange (the marker and its bracket: a solid cylinder of radius 0.04 m and length 0.06 m
//! along `z_6`, centred at `(0, 0, 0.03)` m in {6}), and joint friction
//! `Fv qdot + Fc tanh(qdot/0.01)` with `Fv = (1.5, 1.5, 1.0, 0.3, 0.3, 0.3)` N m s/rad and
//! `Fc = (2.0, 2.0, 1.5, 0.4, 0.4, 0.4)` N m.
//!
//! **Armature.** Both the plant and the controller add a diagonal reflected rotor inertia
//! `I_a = (0.30, 0.30, 0.15, 0.05, 0.05, 0.05)` kg m^2 to `M(q)` ([`ARMATURE`]; the order of
//! magnitude of a 101:1 harmonic drive behind the motor sizes of a UR5, an assumption: UR
//! publishes none). Without it the wrist's `(M^-1)_66` is about 7600 kg^-1 m^-2, so a torque held
//! for 1 ms with `K_d6 = 5` N m s/rad is unstable (`K_d dt (M^-1)_66 > 2`) and the Coulomb
//! term's slope `Fc/0.01` makes RK4 at 1 kHz unstable too; with it both have a wide margin.
//! The controller treats `I_a` as known (a datasheet value) and does not adapt it.
//!
//! **Plant.** State `(q, qdot)`; `qddot = (M(q) + I_a)^-1 (tau - C(q,qdot) qdot - g(q) -
//! friction)` by Cholesky, the torque held over the tick, classical RK4 with `substeps` steps per
//! tick (default 1, i.e. RK4 at 1 kHz).
//!
//! **Velocity-controlled operation** ([`VelocityLoop`]). `Ideal`: the joints follow the command
//! exactly (`qdot = qdot_cmd`, `q += qdot_cmd dt`). `Pi` (default): a stiff joint-velocity PI at
//! the tick rate on the plant's dynamics, `tau = g_nom(q) + a_i (w (qdot_cmd - qdot) + w^2/4
//! int (qdot_cmd - qdot) dt)` with `a_i = M_nom,ii(q) + I_a,i` and bandwidth `w` (default
//! 100 rad/s), clamped to the torque limits, like the arm's own servo.
//!
//! **Placement.** The start configuration is [`Q_START`] = `(0, -1.5, 1.55, -0.05, pi/2, 0)` rad:
//! flange at `(-0.504, -0.109, 0.399)` m in the base frame with `z_6 = -x_b` (horizontal, away
//! from the base) and `y_6 = z_b` (up), far from the UR5 singularities (`cond J` = 8.4). The base
//! pose `T_0b` is then chosen so that at `Q_START` the marker is at a given start pose in frame 0
//! ([`placement`]); with a start pose whose `y_o` is "down" (the left camera's y axis) the base
//! `z_b` is exactly vertical and gravity acts along the cameras' y.

pub use vcc_core::robot::placement::{
    Q_START, facing_pose, placement, start_flange, workspace_centre,
};
pub use vcc_core::robot::ur5::ARMATURE;

use nalgebra::Cholesky;
use vcc_core::control::JointVelocityPi;
use vcc_core::robot::{Chain, CylinderAxis, Friction, InertialParams, LinkInertia, Theta};
use vcc_core::{Error as CoreError, Mat6, Vec3, Vec6};

/// How the true arm differs from the nominal model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantParams {
    /// Factor on all ten inertial parameters of every link (default 1.2).
    pub mass_scale: f64,
    /// The payload rigidly fixed to the flange, in DH frame {6} (default 1 kg, see the module
    /// docs); added to link 6.
    pub payload: LinkInertia,
    /// Joint friction of the true arm.
    pub friction: Friction,
    /// Armature of the true arm, kg m^2.
    pub armature: Vec6,
    /// RK4 steps per control tick (default 1).
    pub substeps: usize,
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            mass_scale: 1.2,
            payload: LinkInertia::solid_cylinder(
                1.0,
                Vec3::new(0.0, 0.0, 0.03),
                0.04,
                0.06,
                CylinderAxis::Z,
            ),
            friction: Friction {
                viscous: Vec6::new(1.5, 1.5, 1.0, 0.3, 0.3, 0.3),
                coulomb: Vec6::new(2.0, 2.0, 1.5, 0.4, 0.4, 0.4),
            },
            armature: Vec6::from(ARMATURE),
            substeps: 1,
        }
    }
}

impl PlantParams {
    /// No mismatch: the nominal arm with the armature and without friction or payload.
    pub fn nominal() -> Self {
        Self {
            mass_scale: 1.0,
            payload: LinkInertia::point_mass(0.0, Vec3::zeros()),
            friction: Friction::ZERO,
            ..Self::default()
        }
    }

    /// The true chain: `nominal` with the mass scale, the payload and the friction.
    pub fn true_chain(&self, nominal: &Chain) -> Result<Chain, CoreError> {
        let mut theta: Theta = nominal.theta() * self.mass_scale;
        let pay = InertialParams::from_link(&self.payload, 6)?.to_vector();
        let mut link6 = theta.fixed_rows_mut::<10>(50);
        link6 += pay;
        let c = nominal.with_theta(&theta)?;
        let mut tf = c.theta_friction();
        tf.fixed_rows_mut::<6>(60).copy_from(&self.friction.viscous);
        tf.fixed_rows_mut::<6>(66).copy_from(&self.friction.coulomb);
        c.with_theta_friction(&tf)
    }
}

/// The rigid-body plant with armature, integrated by RK4 (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ur5Plant {
    chain: Chain,
    armature: Vec6,
    substeps: usize,
    /// Joint angles, rad.
    pub q: Vec6,
    /// Joint velocities, rad/s.
    pub qdot: Vec6,
}

impl Ur5Plant {
    /// A plant with the true `chain` and `armature` (kg m^2), at rest at `q`.
    pub fn new(chain: Chain, armature: Vec6, substeps: usize, q: Vec6) -> Result<Self, CoreError> {
        if armature.iter().any(|a| !(*a >= 0.0)) || substeps == 0 {
            return Err(CoreError::InvalidParameter);
        }
        Ok(Self {
            chain,
            armature,
            substeps,
            q,
            qdot: Vec6::zeros(),
        })
    }

    /// The true chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The true armature, kg m^2.
    pub fn armature(&self) -> &Vec6 {
        &self.armature
    }

    /// `M(q) + I_a`, kg m^2.
    pub fn inertia(&self, q: &Vec6) -> Result<Mat6, CoreError> {
        Ok(self.chain.mass_matrix(q)? + Mat6::from_diagonal(&self.armature))
    }

    /// `qddot = (M + I_a)^-1 (tau - C qdot - g - friction)`, rad/s^2.
    pub fn acceleration(&self, q: &Vec6, qdot: &Vec6, tau: &Vec6) -> Result<Vec6, CoreError> {
        let bias = self.chain.inverse_dynamics(q, qdot, &Vec6::zeros())?;
        let m = self.inertia(q)?;
        let chol = Cholesky::new(m).ok_or(CoreError::NotPositiveDefinite)?;
        let a = chol.solve(&(tau - bias));
        if a.iter().all(|x| x.is_finite()) {
            Ok(a)
        } else {
            Err(CoreError::NonFinite)
        }
    }

    /// Advances by `dt` (s) with the torque `tau` (N m) held: `substeps` classical RK4 steps.
    pub fn step(&mut self, tau: &Vec6, dt: f64) -> Result<(), CoreError> {
        let h = dt / self.substeps as f64;
        for _ in 0..self.substeps {
            let (q, v) = (self.q, self.qdot);
            let a1 = self.acceleration(&q, &v, tau)?;
            let (q2, v2) = (q + v * (h / 2.0), v + a1 * (h / 2.0));
            let a2 = self.acceleration(&q2, &v2, tau)?;
            let (q3, v3) = (q + v2 * (h / 2.0), v + a2 * (h / 2.0));
            let a3 = self.acceleration(&q3, &v3, tau)?;
            let (q4, v4) = (q + v3 * h, v + a3 * h);
            let a4 = self.acceleration(&q4, &v4, tau)?;
            self.q = q + (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0);
            self.qdot = v + (a1 + a2 * 2.0 + a3 * 2.0 + a4) * (h / 6.0);
        }
        Ok(())
    }

    /// Total mechanical energy `1/2 qdot^T (M + I_a) qdot + U(q)`, J.
    pub fn energy(&self) -> Result<f64, CoreError> {
        let k = 0.5 * self.qdot.dot(&(self.inertia(&self.q)? * self.qdot));
        Ok(k + self.chain.potential_energy(&self.q)?)
    }
}

/// How a velocity command reaches the joints (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VelocityLoop {
    /// `qdot = qdot_cmd` exactly.
    Ideal,
    /// Joint-velocity PI with nominal gravity feed-forward; bandwidth in rad/s.
    Pi {
        /// Bandwidth `w`, rad/s.
        bandwidth: f64,
    },
}

impl Default for VelocityLoop {
    fn default() -> Self {
        VelocityLoop::Pi { bandwidth: 100.0 }
    }
}

/// The state of the inner velocity PI (the loop of [`vcc_core::control::JointVelocityPi`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityServo {
    mode: VelocityLoop,
    pi: Option<JointVelocityPi>,
    clamped: bool,
}

impl VelocityServo {
    /// A servo using the nominal model `nominal` and armature (kg m^2) for its feed-forward and
    /// gains.
    pub fn new(nominal: Chain, armature: Vec6, mode: VelocityLoop) -> Self {
        let pi = match mode {
            VelocityLoop::Ideal => None,
            // A bandwidth the PI refuses (not finite or <= 0) leaves the loop ideal.
            VelocityLoop::Pi { bandwidth } => {
                JointVelocityPi::new(nominal, armature, bandwidth).ok()
            }
        };
        Self {
            mode,
            pi,
            clamped: false,
        }
    }

    /// Applies the command for one tick of `dt` s to the plant. Returns the torque used (zero for
    /// the ideal loop); [`VelocityServo::clamped`] tells whether it hit the torque limits.
    pub fn apply(
        &mut self,
        plant: &mut Ur5Plant,
        qdot_cmd: &Vec6,
        dt: f64,
    ) -> Result<Vec6, CoreError> {
        self.clamped = false;
        match (&mut self.pi, self.mode) {
            (Some(pi), VelocityLoop::Pi { .. }) => {
                let tau = pi.torque(&plant.q, &plant.qdot, qdot_cmd, dt)?;
                self.clamped = pi.clamped();
                plant.step(&tau, dt)?;
                Ok(tau)
            }
            _ => {
                plant.q += qdot_cmd * dt;
                plant.qdot = *qdot_cmd;
                Ok(Vec6::zeros())
            }
        }
    }

    /// True if the last [`VelocityServo::apply`] clamped the torque to its limits.
    pub fn clamped(&self) -> bool {
        self.clamped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn true_chain_has_the_payload_and_the_friction() {
        let nom = Chain::ur5();
        let p = PlantParams::default();
        let t = p.true_chain(&nom).unwrap();
        let m6 = t.inertial().last().unwrap().mass();
        assert!((m6 - (0.1879 * 1.2 + 1.0)).abs() < 1e-12);
        assert_eq!(t.friction_params().coulomb, p.friction.coulomb);
    }
}

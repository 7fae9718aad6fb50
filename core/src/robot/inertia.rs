//! Link inertial parameters (docs/method.md §7, §8): the user-facing CoM form and the 10-parameter form
//! `[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` about the origin of DH frame {i}, in {i}
//! axes, in which the dynamics is linear.

use crate::error::{Error, Result};
use crate::so3::skew;
use crate::{Mat3, Vec3};
use nalgebra::SVector;

/// Number of inertial parameters per link.
pub const PARAMS_PER_LINK: usize = 10;

/// Axis of a solid cylinder along one of the link frame's axes (docs/method.md §8).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CylinderAxis {
    /// Along `x_i`.
    X,
    /// Along `y_i`.
    Y,
    /// Along `z_i`.
    Z,
}

/// A link's mass properties in the form a datasheet gives them (docs/method.md §8).
///
/// All in DH frame {i} of the link: `mass` in kg, `com` in m (coordinates in {i}), `inertia_com`
/// in kg m^2 (about the CoM, {i} axes). Validated when a [`Chain`](super::Chain) is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkInertia {
    /// Mass, kg (`>= 0`).
    pub mass: f64,
    /// Centre of mass in {i}, m.
    pub com: Vec3,
    /// Inertia tensor about the CoM in {i} axes, kg m^2 (symmetric, physically consistent).
    pub inertia_com: Mat3,
}

impl LinkInertia {
    /// A point mass `mass` (kg) at `com` (m, in {i}); note that point masses can make `M(q)`
    /// singular (docs/method.md §8).
    pub fn point_mass(mass: f64, com: Vec3) -> Self {
        Self {
            mass,
            com,
            inertia_com: Mat3::zeros(),
        }
    }

    /// A solid cylinder of `mass` (kg), `radius` and `length` (m) centred at `com` (m, in {i})
    /// with its axis along `axis` (docs/method.md §8): axial moment `m r^2/2`, transverse moments
    /// `m (3 r^2 + L^2)/12`, no products of inertia.
    pub fn solid_cylinder(
        mass: f64,
        com: Vec3,
        radius: f64,
        length: f64,
        axis: CylinderAxis,
    ) -> Self {
        let axial = mass * radius * radius / 2.0;
        let trans = mass * (3.0 * radius * radius + length * length) / 12.0;
        let d = match axis {
            CylinderAxis::X => Vec3::new(axial, trans, trans),
            CylinderAxis::Y => Vec3::new(trans, axial, trans),
            CylinderAxis::Z => Vec3::new(trans, trans, axial),
        };
        Self {
            mass,
            com,
            inertia_com: Mat3::from_diagonal(&d),
        }
    }
}

/// A link's 10 inertial parameters about the origin of DH frame {i}, in {i} axes (docs/method.md §7):
/// mass `m` (kg), first moment `h = m c` (kg m) and inertia `I_o = I_com + m(|c|^2 I3 - c c^T)`
/// (kg m^2). Only built through validating constructors, so it is always physically consistent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertialParams {
    m: f64,
    h: Vec3,
    io: Mat3,
}

impl InertialParams {
    /// Parameters of a massless link (all zero).
    pub const ZERO: InertialParams = InertialParams {
        m: 0.0,
        h: Vec3::new(0.0, 0.0, 0.0),
        io: Mat3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// Converts and validates the CoM form (docs/method.md §7: `I = I_com + m(|c|^2 I3 - c c^T)`).
    /// `link` (1-based DH link number) labels the error: [`Error::NonFinite`],
    /// [`Error::NegativeMass`] or [`Error::InvalidInertia`] (asymmetric tensor, or principal moments
    /// about the CoM negative or violating the triangle inequality).
    pub fn from_link(l: &LinkInertia, link: u8) -> Result<Self> {
        let (m, c) = (l.mass, l.com);
        if !m.is_finite() || c.iter().chain(l.inertia_com.iter()).any(|x| !x.is_finite()) {
            return Err(Error::NonFinite);
        }
        if m < 0.0 {
            return Err(Error::NegativeMass { link, mass: m });
        }
        let ic = symmetric(&l.inertia_com, link)?;
        check_principal_moments(&ic, m * c.norm_squared(), link)?;
        Ok(Self::from_com_unchecked(m, &c, &ic))
    }

    /// The conversion without validation (for trusted constants such as the UR5's).
    pub(crate) fn from_com_unchecked(m: f64, c: &Vec3, ic: &Mat3) -> Self {
        let io = ic + (Mat3::identity() * c.norm_squared() - c * c.transpose()) * m;
        Self { m, h: c * m, io }
    }

    /// Reads and validates a 10-vector `[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]`
    /// (kg, kg m, kg m^2; about the {i} origin, {i} axes; docs/method.md §7). It is accepted if it is
    /// the parameter vector of a physical body: `m >= 0`, `h = 0` when `m = 0`, and the inertia
    /// about the CoM `I_o - (|h|^2 I3 - h h^T)/m` passes the checks of [`from_link`](Self::from_link).
    pub fn from_vector(v: &SVector<f64, PARAMS_PER_LINK>, link: u8) -> Result<Self> {
        if v.iter().any(|x| !x.is_finite()) {
            return Err(Error::NonFinite);
        }
        let m = v.fixed_rows::<1>(0).x;
        let h = v.fixed_rows::<3>(1).into_owned();
        let i6 = v.fixed_rows::<6>(4).into_owned();
        let io = Mat3::new(
            i6.x, i6.y, i6.w, //
            i6.y, i6.z, i6.a, //
            i6.w, i6.a, i6.b,
        );
        if m < 0.0 {
            return Err(Error::NegativeMass { link, mass: m });
        }
        let ic = if m > 0.0 {
            io - (Mat3::identity() * h.norm_squared() - h * h.transpose()) / m
        } else if h.iter().all(|x| *x == 0.0) {
            io
        } else {
            return Err(Error::InvalidInertia { link });
        };
        // rounding of the parallel-axis term is relative to |I_o|, so is the tolerance
        check_principal_moments(&ic, io.abs().max(), link)?;
        Ok(Self { m, h, io })
    }

    /// The 10-vector `[m, m cx, m cy, m cz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz]` (docs/method.md §7 order).
    pub fn to_vector(&self) -> SVector<f64, PARAMS_PER_LINK> {
        let (h, i) = (&self.h, &self.io);
        SVector::<f64, PARAMS_PER_LINK>::from([
            self.m, h.x, h.y, h.z, i.m11, i.m12, i.m22, i.m13, i.m23, i.m33,
        ])
    }

    /// Mass `m`, kg.
    pub fn mass(&self) -> f64 {
        self.m
    }

    /// First moment `h = m c`, kg m, in {i}.
    pub fn first_moment(&self) -> Vec3 {
        self.h
    }

    /// Inertia about the {i} origin in {i} axes, kg m^2.
    pub fn inertia_origin(&self) -> Mat3 {
        self.io
    }

    /// Centre of mass `c = h/m` in {i} (m); `None` for a massless link.
    pub fn com(&self) -> Option<Vec3> {
        (self.m > 0.0).then(|| self.h / self.m)
    }

    /// Inertia about the CoM in {i} axes (kg m^2): `I_o - m(|c|^2 I3 - c c^T)`.
    pub fn inertia_com(&self) -> Mat3 {
        if self.m > 0.0 {
            self.io
                - (Mat3::identity() * self.h.norm_squared() - self.h * self.h.transpose()) / self.m
        } else {
            self.io
        }
    }

    /// The link's 6x6 spatial inertia about the {i} origin for twists `[v; w]` (v = velocity of
    /// the origin), rotated into the axes of `r` (`r = R_0i` gives base axes):
    /// `[[m I3, -S(h)], [S(h), I_o]]`, kinetic energy `1/2 [v; w]^T M [v; w]`.
    pub(crate) fn spatial(&self, r: &Mat3) -> nalgebra::Matrix6<f64> {
        let h = r * self.h;
        let io = r * self.io * r.transpose();
        let s = skew(&h);
        let mut out = nalgebra::Matrix6::<f64>::zeros();
        out.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Mat3::identity() * self.m));
        out.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-s));
        out.fixed_view_mut::<3, 3>(3, 0).copy_from(&s);
        out.fixed_view_mut::<3, 3>(3, 3).copy_from(&io);
        out
    }
}

/// Checks symmetry (relative tolerance 1e-9) and returns the symmetrised tensor.
fn symmetric(i: &Mat3, link: u8) -> Result<Mat3> {
    let scale = i.abs().max();
    if (i - i.transpose()).abs().max() > 1e-9 * scale {
        return Err(Error::InvalidInertia { link });
    }
    Ok((i + i.transpose()) * 0.5)
}

/// Principal moments `l` of the symmetric `ic` must satisfy `l_k >= 0` and
/// `l_a + l_b >= l_c` (the triangle inequality), to a tolerance of `1e-9 * max(|ic|, extra)`.
fn check_principal_moments(ic: &Mat3, extra: f64, link: u8) -> Result<()> {
    let scale = ic.abs().max().max(extra);
    if scale == 0.0 {
        return Ok(());
    }
    let tol = 1e-9 * scale;
    let eig = ic
        .try_symmetric_eigen(1e-15 * scale, 200)
        .ok_or(Error::InvalidInertia { link })?
        .eigenvalues;
    let (lmin, lmax, sum) = (eig.min(), eig.max(), eig.sum());
    if lmin < -tol || sum - 2.0 * lmax < -tol {
        return Err(Error::InvalidInertia { link });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_round_trip_and_parallel_axis() {
        let l = LinkInertia {
            mass: 2.0,
            com: Vec3::new(0.1, -0.2, 0.05),
            inertia_com: Mat3::new(
                0.03, 0.001, -0.002, 0.001, 0.02, 0.0005, -0.002, 0.0005, 0.04,
            ),
        };
        let p = InertialParams::from_link(&l, 1).unwrap();
        let v = p.to_vector();
        let c = l.com;
        // Ixx about the origin = Ixx_com + m (cy^2 + cz^2); Ixy = Ixy_com - m cx cy
        assert!((v[4] - (0.03 + 2.0 * (c.y * c.y + c.z * c.z))).abs() < 1e-15);
        assert!((v[5] - (0.001 - 2.0 * c.x * c.y)).abs() < 1e-15);
        let p2 = InertialParams::from_vector(&v, 1).unwrap();
        assert!((p2.inertia_com() - l.inertia_com).abs().max() < 1e-15);
        assert!((p2.com().unwrap() - c).norm() < 1e-15);
    }

    #[test]
    fn rejects_unphysical_bodies() {
        let mut l = LinkInertia::solid_cylinder(1.0, Vec3::zeros(), 0.05, 0.3, CylinderAxis::Z);
        assert!(InertialParams::from_link(&l, 3).is_ok());
        l.mass = -1.0;
        assert_eq!(
            InertialParams::from_link(&l, 3),
            Err(Error::NegativeMass {
                link: 3,
                mass: -1.0
            })
        );
        l.mass = 1.0;
        l.inertia_com = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, 2.5)); // 1 + 1 < 2.5
        assert_eq!(
            InertialParams::from_link(&l, 2),
            Err(Error::InvalidInertia { link: 2 })
        );
        l.inertia_com = Mat3::new(1.0, 0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0); // asymmetric
        assert_eq!(
            InertialParams::from_link(&l, 2),
            Err(Error::InvalidInertia { link: 2 })
        );
        l.inertia_com = Mat3::from_diagonal(&Vec3::new(-0.1, 1.0, 1.0));
        assert!(InertialParams::from_link(&l, 2).is_err());
        l.inertia_com = Mat3::identity();
        l.com.x = f64::NAN;
        assert_eq!(InertialParams::from_link(&l, 2), Err(Error::NonFinite));
        // massless with a first moment
        let mut v = SVector::<f64, 10>::zeros();
        v[1] = 0.1;
        assert_eq!(
            InertialParams::from_vector(&v, 4),
            Err(Error::InvalidInertia { link: 4 })
        );
        // a thin rod (I_axial = 0, Ia + Ib = Ic exactly) and a point mass are physical
        let rod = LinkInertia {
            mass: 1.0,
            com: Vec3::x(),
            inertia_com: Mat3::from_diagonal(&Vec3::new(0.0, 0.1, 0.1)),
        };
        assert!(InertialParams::from_link(&rod, 1).is_ok());
        let pm = LinkInertia::point_mass(1.0, Vec3::new(0.3, 0.1, 0.0));
        let p = InertialParams::from_link(&pm, 1).unwrap();
        assert!(InertialParams::from_vector(&p.to_vector(), 1).is_ok());
    }
}

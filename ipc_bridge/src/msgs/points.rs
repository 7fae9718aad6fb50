//! The point slots shared by [`super::StereoFeatures`] and [`super::Target`]: up to
//! [`MAX_POINTS`] left/right pixel pairs, the first `n_points` in use, bit `i` of `valid_mask`
//! set when pair `i` is valid. Both messages expose these functions as methods.

use super::MAX_POINTS;
use vcc_core::Vec2;
use vcc_core::marker::{CORNERS, StereoObservation};

/// Borrowed point slots of a message.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Slots<'a> {
    pub n_points: u32,
    pub valid_mask: u32,
    pub left: &'a [[f64; 2]; MAX_POINTS],
    pub right: &'a [[f64; 2]; MAX_POINTS],
}

/// Mutably borrowed point slots of a message.
#[derive(Debug)]
pub(crate) struct SlotsMut<'a> {
    pub n_points: &'a mut u32,
    pub valid_mask: &'a mut u32,
    pub left: &'a mut [[f64; 2]; MAX_POINTS],
    pub right: &'a mut [[f64; 2]; MAX_POINTS],
}

impl Slots<'_> {
    /// Whether slot `i` is in use and valid.
    pub fn is_valid(&self, i: usize) -> bool {
        i < MAX_POINTS && i < self.n_points as usize && self.valid_mask & (1u32 << i) != 0
    }

    /// The pixel pair of slot `i` if it is valid.
    pub fn point(&self, i: usize) -> Option<([f64; 2], [f64; 2])> {
        if self.is_valid(i) {
            Some((*self.left.get(i)?, *self.right.get(i)?))
        } else {
            None
        }
    }

    /// The four marker corners `c1..c4` (slots 0..3).
    pub fn observation(self) -> crate::Result<StereoObservation> {
        let mut left = [Vec2::zeros(); CORNERS];
        let mut right = [Vec2::zeros(); CORNERS];
        for (i, (l, r)) in left.iter_mut().zip(right.iter_mut()).enumerate() {
            let Some((pl, pr)) = self.point(i) else {
                return Err(crate::IpcError::PointMissing {
                    index: u8::try_from(i).unwrap_or(u8::MAX),
                });
            };
            *l = Vec2::new(pl[0], pl[1]);
            *r = Vec2::new(pr[0], pr[1]);
        }
        Ok(StereoObservation { left, right })
    }
}

impl SlotsMut<'_> {
    /// Writes slot `i` (`None` = invalid, coordinates zeroed) and grows `n_points` to cover it.
    /// Slots at or beyond [`MAX_POINTS`] are ignored.
    pub fn set_point(&mut self, i: usize, pair: Option<([f64; 2], [f64; 2])>) {
        let (Some(l), Some(r)) = (self.left.get_mut(i), self.right.get_mut(i)) else {
            return;
        };
        let bit = 1u32 << i;
        match pair {
            Some((pl, pr)) => {
                *l = pl;
                *r = pr;
                *self.valid_mask |= bit;
            }
            None => {
                *l = [0.0; 2];
                *r = [0.0; 2];
                *self.valid_mask &= !bit;
            }
        }
        // i < MAX_POINTS = 8, so the cast is exact.
        *self.n_points = (*self.n_points).max(i as u32 + 1);
    }

    /// Slots 0..3 from an observation's corners, all valid.
    pub fn set_observation(&mut self, obs: &StereoObservation) {
        for (i, (l, r)) in obs.left.iter().zip(obs.right.iter()).enumerate() {
            self.set_point(i, Some(([l.x, l.y], [r.x, r.y])));
        }
    }
}

/// The inherent point methods of a message with `n_points`, `valid_mask`, `left` and `right`.
macro_rules! point_methods {
    ($t:ty) => {
        impl $t {
            fn slots(&self) -> crate::msgs::points::Slots<'_> {
                crate::msgs::points::Slots {
                    n_points: self.n_points,
                    valid_mask: self.valid_mask,
                    left: &self.left,
                    right: &self.right,
                }
            }

            fn slots_mut(&mut self) -> crate::msgs::points::SlotsMut<'_> {
                crate::msgs::points::SlotsMut {
                    n_points: &mut self.n_points,
                    valid_mask: &mut self.valid_mask,
                    left: &mut self.left,
                    right: &mut self.right,
                }
            }

            /// Whether point slot `i` is in use and valid.
            pub fn is_valid(&self, i: usize) -> bool {
                self.slots().is_valid(i)
            }

            /// The pixel pair `(left, right)` of slot `i` (px) if it is valid.
            pub fn point(&self, i: usize) -> Option<([f64; 2], [f64; 2])> {
                self.slots().point(i)
            }

            /// Writes slot `i` (`None` = invalid, coordinates zeroed) and grows `n_points` to
            /// cover it. Slots at or beyond [`crate::msgs::MAX_POINTS`] are ignored.
            pub fn set_point(&mut self, i: usize, pair: Option<([f64; 2], [f64; 2])>) {
                self.slots_mut().set_point(i, pair)
            }

            /// The four marker corners `c1..c4` (slots 0..3, px) as a
            /// [`vcc_core::marker::StereoObservation`]; [`crate::IpcError::PointMissing`] if one
            /// of them is not valid. Validate the message first.
            pub fn to_observation(&self) -> crate::Result<vcc_core::marker::StereoObservation> {
                self.slots().observation()
            }

            /// Slots 0..3 from an observation's corners (px), all valid; `n_points` grows to at
            /// least 4. Everything else is left as it is.
            pub fn set_observation(&mut self, obs: &vcc_core::marker::StereoObservation) {
                self.slots_mut().set_observation(obs)
            }
        }
    };
}
pub(crate) use point_methods;

//! Image rendering of ArUco markers through a calibrated camera (`vcc sim-camera --render`).
//!
//! Every marker is a square of side `2 * half` (m) on the plane `z_o = 0` of its object frame
//! (docs/method.md §9: corners `c1 = (+h,-h)`, `c2 = (-h,-h)`, `c3 = (-h,+h)`, `c4 = (+h,+h)`),
//! textured with a `DICT_4X4_50` code of OpenCV ([`aruco`]): 6 x 6 cells, the outer ring black,
//! the inner 4 x 4 the code, surrounded by a white quiet zone one cell wide, on a grey
//! background. The texture is laid as `ipc_bridge/python/perception.py` (`CORNER_ORDER`, the one
//! place the corner order is defined) expects a printed marker to be mounted: marker-image column
//! `col` runs along `+x_o` from `x_o = -h`, row `row` along `+y_o` from `y_o = -h`, so the
//! printed top-left corner is `c2`, top-right `c1`, bottom-right `c4`, bottom-left `c3`, and the
//! face reads un-mirrored from the `-z_o` side (`z_o` points into the printed face, away from the
//! cameras, as the flange marker of the UR5 scenarios is mounted).
//!
//! **Pixels.** Pixel `(col, row)` covers `[col - 0.5, col + 0.5] x [row - 0.5, row + 0.5]` in
//! image coordinates (its centre at `(col, row)`, as in OpenCV), so the corners a detector finds
//! compare directly with [`vcc_core::camera::Camera::project`]. The image is formed through the
//! camera's true intrinsics and distortion: each pixel's grid corners are back-projected
//! (undistortion, ray, plane intersection) and `SUPERSAMPLE x SUPERSAMPLE` points per pixel are
//! shaded (area anti-aliasing). Motion blur averages several poses over the exposure; sensor noise
//! is Gaussian per pixel (grey levels, clamped to 0..255), independent within an image: read from
//! a table of [`NOISE_TABLE`] samples drawn once, at a random start per image.
//!
//! **Speed** (the simulated camera renders a pair per frame period): the rays of the pixel grid
//! are computed once per camera (undistortion is iterative), a pixel whose four grid corners fall
//! in one cell of the marker is shaded once instead of supersampled (the same value), and the
//! noise is a table look-up.

pub mod aruco;

use rand::Rng;
use rand_distr::{Distribution, Normal};
use vcc_core::camera::Camera;
use vcc_core::{Mat3, Vec2, Vec3};

/// Sub-samples per pixel side (area anti-aliasing).
pub const SUPERSAMPLE: usize = 5;

/// Smallest length of the table of sensor-noise samples (2^22: an image of up to 2 Mpx reads a
/// window at a random start, so windows of consecutive frames rarely overlap much).
pub const NOISE_TABLE: usize = 1 << 22;

/// Grey levels of the rendered scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shades {
    /// Background, 0..255.
    pub background: f32,
    /// Black cells.
    pub black: f32,
    /// White cells and the quiet zone.
    pub white: f32,
}

impl Default for Shades {
    fn default() -> Self {
        Self {
            background: 110.0,
            black: 25.0,
            white: 230.0,
        }
    }
}

/// One marker to draw: dictionary id, half side (m) and pose `(p, R_0o)` in frame 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerDraw {
    /// `DICT_4X4_50` id, `< 50` (others are not drawn).
    pub id: usize,
    /// Half the side of the black square, m.
    pub half: f64,
    /// Centre o in frame 0, m.
    pub p: Vec3,
    /// `R_0o`.
    pub r: Mat3,
}

/// Errors of the renderer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum RenderError {
    /// The output buffer does not have `width * height * channels` bytes.
    #[error("output buffer has {got} bytes, the image needs {need}")]
    BufferSize {
        /// Bytes given.
        got: usize,
        /// Bytes needed.
        need: usize,
    },
    /// Channels other than 1 (mono8) or 3 (bgr8).
    #[error("unsupported channel count {0} (1 or 3)")]
    Channels(usize),
    /// The thread rendering one image of a pair panicked (a caller rendering in parallel).
    #[error("the rendering thread of the {0} image panicked")]
    Thread(&'static str),
}

/// Marker colour at object coordinates `(x, y)` (m), `None` outside the quiet zone.
fn shade_at(m: &MarkerDraw, code: u16, x: f64, y: f64, s: &Shades) -> Option<f32> {
    let cell = 2.0 * m.half / 6.0;
    let u = (x + m.half) / cell; // marker-image column coordinate, 0..6 on the black square
    let v = (y + m.half) / cell; // row coordinate
    if !(-1.0..7.0).contains(&u) || !(-1.0..7.0).contains(&v) {
        return None;
    }
    if !(0.0..6.0).contains(&u) || !(0.0..6.0).contains(&v) {
        return Some(s.white);
    }
    // 0 <= u, v < 6: the casts are exact cell indices.
    let (col, row) = (u as usize, v as usize);
    if col == 0 || row == 0 || col == 5 || row == 5 {
        return Some(s.black);
    }
    let bit = 4 * (row - 1) + (col - 1);
    Some(if code >> bit & 1 == 1 {
        s.white
    } else {
        s.black
    })
}

/// The region of the marker plane a point `(x, y)` (m) lies in: a cell of the 8 x 8 grid of
/// the black square and its quiet zone (column, row from -1), or outside it (on which side:
/// 0 left, 1 right, 2 above, 3 below, tested in that order).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Region {
    Inside(i32, i32),
    Outside(u8),
}

fn region(m: &MarkerDraw, x: f64, y: f64) -> Region {
    let cell = 2.0 * m.half / 6.0;
    let u = (x + m.half) / cell;
    let v = (y + m.half) / cell;
    if u < -1.0 {
        Region::Outside(0)
    } else if u >= 7.0 {
        Region::Outside(1)
    } else if v < -1.0 {
        Region::Outside(2)
    } else if v >= 7.0 {
        Region::Outside(3)
    } else {
        // -1 <= u, v < 7: floor fits an i32.
        Region::Inside(u.floor() as i32, v.floor() as i32)
    }
}

/// Object-plane coordinates `(x_o, y_o)` (m) seen along `ray` (frame 0, from the camera
/// centre; NaN = no ray), or `None` if the ray misses the plane in front of the camera.
fn back_project(cam: &Camera, m: &MarkerDraw, ray: &Vec3) -> Option<(f64, f64)> {
    if !ray.x.is_finite() {
        return None;
    }
    let n = m.r.column(2).into_owned();
    let denom = n.dot(ray);
    if denom.abs() < 1e-12 {
        return None;
    }
    let t = n.dot(&(m.p - cam.centre)) / denom;
    if t <= 0.0 {
        return None;
    }
    let d = cam.centre + ray * t - m.p;
    Some((m.r.column(0).dot(&d), m.r.column(1).dot(&d)))
}

/// A renderer for one image size, with its accumulation buffer (allocated once).
#[derive(Debug, Clone)]
pub struct Renderer {
    width: usize,
    height: usize,
    acc: Vec<f32>,
    layer: Vec<f32>,
    grid: Vec<Option<(f64, f64)>>,
    /// The rays (frame 0) of the pixel-grid corners `(col - 0.5, row - 0.5)`, `col` in
    /// `0..=width`, `row` in `0..=height`, of the camera `rays_of` (undistortion is the costly
    /// part of the back-projection and the camera does not move: computed once per camera).
    rays: Vec<Vec3>,
    rays_of: Option<Camera>,
    /// Sensor-noise samples (grey levels) drawn once for `noise_sigma`; each image reads
    /// `width * height` consecutive ones from a random start (drawing 2 x 307 200 Gaussian
    /// samples per 640x480 pair was most of the frame's time).
    noise: Vec<f32>,
    noise_sigma: f64,
    /// Grey levels.
    pub shades: Shades,
}

impl Renderer {
    /// A renderer for `width x height` images.
    pub fn new(width: u32, height: u32) -> Self {
        let (w, h) = (width as usize, height as usize);
        Self {
            width: w,
            height: h,
            acc: vec![0.0; w * h],
            layer: vec![0.0; w * h],
            grid: Vec::new(),
            rays: Vec::new(),
            rays_of: None,
            noise: Vec::new(),
            noise_sigma: 0.0,
            shades: Shades::default(),
        }
    }

    /// Fills [`Renderer::noise`] with Gaussian samples of standard deviation `sigma` (grey
    /// levels) unless it already holds them: at least `NOISE_TABLE` and twice `n_px` values.
    fn prepare_noise<R: Rng + ?Sized>(&mut self, sigma: f64, n_px: usize, rng: &mut R) {
        let len = NOISE_TABLE.max(2 * n_px);
        if self.noise_sigma == sigma && self.noise.len() >= len {
            return;
        }
        self.noise.clear();
        if let Ok(n) = Normal::new(0.0, sigma) {
            self.noise.extend((0..len).map(|_| n.sample(rng) as f32));
        }
        self.noise_sigma = sigma;
    }

    /// Fills [`Renderer::rays`] for `cam` unless they are already its.
    fn prepare_rays(&mut self, cam: &Camera) {
        if self.rays_of.as_ref() == Some(cam) {
            return;
        }
        let (w, h) = (self.width + 1, self.height + 1);
        self.rays.clear();
        self.rays.reserve(w * h);
        for j in 0..h {
            for i in 0..w {
                let px = Vec2::new(i as f64 - 0.5, j as f64 - 0.5);
                let ray = cam
                    .undistort_pixel(&px)
                    .map_or(Vec3::repeat(f64::NAN), |ideal| cam.ray(&ideal));
                self.rays.push(ray);
            }
        }
        self.rays_of = Some(*cam);
    }

    /// Draws one marker into `layer` (which holds the scene below it).
    fn draw_marker(&mut self, cam: &Camera, m: &MarkerDraw) {
        let Some(&code) = aruco::DICT_4X4_50.get(m.id) else {
            return;
        };
        // Bounding box of the quiet zone's projection, widened for lens curvature.
        let q = m.half * 8.0 / 6.0;
        let mut lo = Vec2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = Vec2::new(f64::NEG_INFINITY, f64::NEG_INFINITY);
        let steps = 8;
        for i in 0..=steps {
            let a = -q + 2.0 * q * f64::from(i) / f64::from(steps);
            for (x, y) in [(a, -q), (a, q), (-q, a), (q, a)] {
                let pt = m.p + m.r * Vec3::new(x, y, 0.0);
                match cam.project(&pt) {
                    Ok(px) if px.x.is_finite() && px.y.is_finite() => {
                        lo = lo.inf(&px);
                        hi = hi.sup(&px);
                    }
                    _ => return, // behind the camera: not drawn
                }
            }
        }
        let (w, h) = (self.width as f64, self.height as f64);
        if hi.x < -1.0 || hi.y < -1.0 || lo.x > w || lo.y > h {
            return;
        }
        let c0 = (lo.x - 2.0).floor().max(0.0) as usize;
        let r0 = (lo.y - 2.0).floor().max(0.0) as usize;
        let c1 = ((hi.x + 2.0).ceil().min(w - 1.0)).max(0.0) as usize;
        let r1 = ((hi.y + 2.0).ceil().min(h - 1.0)).max(0.0) as usize;
        if c1 < c0 || r1 < r0 {
            return;
        }
        let gw = c1 - c0 + 2;
        let gh = r1 - r0 + 2;
        self.grid.clear();
        let stride = self.width + 1;
        for j in 0..gh {
            for i in 0..gw {
                let ray = self
                    .rays
                    .get((r0 + j) * stride + c0 + i)
                    .copied()
                    .unwrap_or(Vec3::repeat(f64::NAN));
                self.grid.push(back_project(cam, m, &ray));
            }
        }
        let s = SUPERSAMPLE;
        let inv = 1.0 / s as f64;
        for row in r0..=r1 {
            for col in c0..=c1 {
                let (i, j) = (col - c0, row - r0);
                let g = |di: usize, dj: usize| self.grid.get((j + dj) * gw + i + di).copied();
                let (Some(Some(a)), Some(Some(b)), Some(Some(c)), Some(Some(d))) =
                    (g(0, 0), g(1, 0), g(0, 1), g(1, 1))
                else {
                    continue;
                };
                // A pixel whose four grid corners lie in one region (one cell, the quiet zone
                // or all on one side outside it) is that region only: the sub-samples are
                // bilinear (convex) combinations of the corners and every region is a convex
                // rectangle or half-plane, so the supersampled result would be the same.
                let regions = [a, b, c, d].map(|(x, y)| region(m, x, y));
                if regions.iter().all(|r| *r == regions[0]) {
                    match regions[0] {
                        Region::Outside(_) => {}
                        Region::Inside(_, _) => {
                            let mx = 0.25 * (a.0 + b.0 + c.0 + d.0);
                            let my = 0.25 * (a.1 + b.1 + c.1 + d.1);
                            if let (Some(v), Some(px)) = (
                                shade_at(m, code, mx, my, &self.shades),
                                self.layer.get_mut(row * self.width + col),
                            ) {
                                *px = v;
                            }
                        }
                    }
                    continue;
                }
                let mut covered = 0usize;
                let mut sum = 0.0f32;
                for sj in 0..s {
                    let fy = (sj as f64 + 0.5) * inv;
                    for si in 0..s {
                        let fx = (si as f64 + 0.5) * inv;
                        // Bilinear interpolation of the plane coordinates inside the pixel.
                        let x = (1.0 - fy) * ((1.0 - fx) * a.0 + fx * b.0)
                            + fy * ((1.0 - fx) * c.0 + fx * d.0);
                        let y = (1.0 - fy) * ((1.0 - fx) * a.1 + fx * b.1)
                            + fy * ((1.0 - fx) * c.1 + fx * d.1);
                        if let Some(v) = shade_at(m, code, x, y, &self.shades) {
                            covered += 1;
                            sum += v;
                        }
                    }
                }
                if covered > 0
                    && let Some(px) = self.layer.get_mut(row * self.width + col)
                {
                    let f = covered as f32 / (s * s) as f32;
                    *px = (1.0 - f) * *px + sum / (s * s) as f32;
                }
            }
        }
    }

    /// Renders the markers as `cam` sees them into `out` (`width * height * channels` bytes,
    /// row-major; `channels` 1 = mono8, 3 = bgr8 with equal channels).
    ///
    /// `exposure` holds the marker sets at the sub-instants of the exposure (one set = no motion
    /// blur; several = their average, the motion blur). Markers are drawn far to near (the
    /// nearer one occludes). `noise_sigma` is the standard deviation of the per-pixel Gaussian
    /// sensor noise in grey levels (0 = none).
    pub fn render<R: Rng + ?Sized>(
        &mut self,
        cam: &Camera,
        exposure: &[Vec<MarkerDraw>],
        noise_sigma: f64,
        rng: &mut R,
        channels: usize,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        if channels != 1 && channels != 3 {
            return Err(RenderError::Channels(channels));
        }
        let need = self.width * self.height * channels;
        if out.len() != need {
            return Err(RenderError::BufferSize {
                got: out.len(),
                need,
            });
        }
        self.prepare_rays(cam);
        self.acc.iter_mut().for_each(|v| *v = 0.0);
        let n_sub = exposure.len().max(1);
        for markers in exposure {
            let bg = self.shades.background;
            self.layer.iter_mut().for_each(|v| *v = bg);
            let mut order: Vec<&MarkerDraw> = markers.iter().collect();
            order.sort_by(|a, b| cam.depth(&b.p).total_cmp(&cam.depth(&a.p)));
            for m in order {
                self.draw_marker(cam, m);
            }
            for (a, l) in self.acc.iter_mut().zip(&self.layer) {
                *a += *l;
            }
        }
        if exposure.is_empty() {
            let bg = self.shades.background;
            self.acc.iter_mut().for_each(|v| *v = bg);
        }
        let scale = 1.0 / n_sub as f32;
        let n_px = self.acc.len();
        let noise: &[f32] = if noise_sigma > 0.0 {
            self.prepare_noise(noise_sigma, n_px, rng);
            let start = rng.random_range(0..=self.noise.len().saturating_sub(n_px));
            self.noise.get(start..start + n_px).unwrap_or(&[])
        } else {
            &[]
        };
        // Round half up and clamp (v + 0.5 >= 0.5 for v >= 0; below 0 saturates to 0).
        let quantise = |v: f32| (v + 0.5).clamp(0.0, 255.0) as u8;
        match (channels, noise.len() == n_px) {
            (1, true) => {
                for ((d, a), n) in out.iter_mut().zip(&self.acc).zip(noise) {
                    *d = quantise(*a * scale + *n);
                }
            }
            (1, false) => {
                for (d, a) in out.iter_mut().zip(&self.acc) {
                    *d = quantise(*a * scale);
                }
            }
            _ => {
                for (i, (dst, a)) in out.chunks_exact_mut(channels).zip(&self.acc).enumerate() {
                    let b = quantise(*a * scale + noise.get(i).copied().unwrap_or(0.0));
                    dst.iter_mut().for_each(|d| *d = b);
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use vcc_core::camera::{Distortion, Intrinsics, look_at};

    fn camera() -> Camera {
        let c = Vec3::new(0.0, 0.0, -1.0);
        let r = look_at(&c, &Vec3::zeros()).unwrap();
        Camera::new(
            Intrinsics::new(800.0, 800.0, 320.0, 240.0, 0.0).unwrap(),
            Distortion::NONE,
            r,
            c,
            640,
            480,
        )
        .unwrap()
    }

    #[test]
    fn cells_follow_the_dictionary() {
        let m = MarkerDraw {
            id: 0,
            half: 0.075,
            p: Vec3::zeros(),
            r: Mat3::identity(),
        };
        let s = Shades::default();
        let cell = 0.15 / 6.0;
        // Centre of marker-image cell (col, row): x = (col + 0.5) cell - h, y = (row + 0.5) cell - h.
        let at = |col: f64, row: f64| {
            shade_at(
                &m,
                aruco::DICT_4X4_50[0],
                (col + 0.5) * cell - 0.075,
                (row + 0.5) * cell - 0.075,
                &s,
            )
        };
        assert_eq!(at(0.0, 0.0), Some(s.black)); // border ring
        assert_eq!(at(-1.0, 2.0), Some(s.white)); // quiet zone
        assert_eq!(at(-2.5, 2.0), None); // outside
        // id 0, first code row 1,0,1,1 (OpenCV): cells (1,1) white, (2,1) black.
        assert_eq!(at(1.0, 1.0), Some(s.white));
        assert_eq!(at(2.0, 1.0), Some(s.black));
    }

    /// The uniform-pixel shortcut and the cached rays give what supersampling every pixel of
    /// the marker's box with freshly back-projected grid corners gives (a distorted camera, a
    /// tilted marker).
    #[test]
    fn the_shortcuts_match_full_supersampling() {
        let c = Vec3::new(0.05, -0.02, -0.9);
        let r = look_at(&c, &Vec3::zeros()).unwrap();
        let cam = Camera::new(
            Intrinsics::new(700.0, 690.0, 330.0, 235.0, 0.0).unwrap(),
            Distortion {
                k1: -0.2,
                k2: 0.05,
                ..Distortion::NONE
            },
            r,
            c,
            640,
            480,
        )
        .unwrap();
        let m = MarkerDraw {
            id: 7,
            half: 0.075,
            p: Vec3::new(0.01, 0.02, 0.0),
            r: vcc_core::so3::exp(&Vec3::new(0.3, -0.4, 0.2)),
        };
        let mut rd = Renderer::new(640, 480);
        let mut out = vec![0u8; 640 * 480];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        rd.render(&cam, &[vec![m]], 0.0, &mut rng, 1, &mut out)
            .unwrap();
        let code = aruco::DICT_4X4_50[7];
        let s = Shades::default();
        let corner = |col: usize, row: usize| {
            let px = Vec2::new(col as f64 - 0.5, row as f64 - 0.5);
            let ray = cam.ray(&cam.undistort_pixel(&px).unwrap());
            back_project(&cam, &m, &ray).unwrap()
        };
        let (mut checked, mut marker_px) = (0, 0);
        for row in 150..330 {
            for col in 220..420 {
                let (a, b, cc, d) = (
                    corner(col, row),
                    corner(col + 1, row),
                    corner(col, row + 1),
                    corner(col + 1, row + 1),
                );
                let n = SUPERSAMPLE;
                let mut sum = 0.0f32;
                let mut covered = 0;
                for sj in 0..n {
                    let fy = (sj as f64 + 0.5) / n as f64;
                    for si in 0..n {
                        let fx = (si as f64 + 0.5) / n as f64;
                        let x = (1.0 - fy) * ((1.0 - fx) * a.0 + fx * b.0)
                            + fy * ((1.0 - fx) * cc.0 + fx * d.0);
                        let y = (1.0 - fy) * ((1.0 - fx) * a.1 + fx * b.1)
                            + fy * ((1.0 - fx) * cc.1 + fx * d.1);
                        if let Some(v) = shade_at(&m, code, x, y, &s) {
                            covered += 1;
                            sum += v;
                        }
                    }
                }
                let f = covered as f32 / (n * n) as f32;
                let want = ((1.0 - f) * s.background + sum / (n * n) as f32).round();
                let got = f32::from(out[row * 640 + col]);
                assert!(
                    (got - want).abs() <= 1.0,
                    "pixel ({col}, {row}): {got} vs {want}"
                );
                checked += 1;
                marker_px += usize::from(covered > 0);
            }
        }
        assert_eq!(checked, 180 * 200);
        assert!(marker_px > 5000, "the marker covers only {marker_px} px");
    }

    #[test]
    fn renders_a_marker_where_it_projects() {
        let cam = camera();
        let mut rd = Renderer::new(640, 480);
        let m = MarkerDraw {
            id: 0,
            half: 0.075,
            p: Vec3::zeros(),
            r: Mat3::identity(),
        };
        let mut out = vec![0u8; 640 * 480];
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        rd.render(&cam, &[vec![m]], 0.0, &mut rng, 1, &mut out)
            .unwrap();
        let px = |u: usize, v: usize| out[v * 640 + u];
        assert_eq!(px(5, 5), 110); // background
        // The black border ring just inside corner c2 = (-h, -h).
        let c2 = cam.project(&Vec3::new(-0.07, -0.07, 0.0)).unwrap();
        assert!(px(c2.x.round() as usize, c2.y.round() as usize) < 60);
        assert!(matches!(
            rd.render(&cam, &[vec![m]], 0.0, &mut rng, 1, &mut out[1..]),
            Err(RenderError::BufferSize { .. })
        ));
    }
}

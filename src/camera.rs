//! The depth camera: pinhole intrinsics, the colour lens's distortion, and the intrinsics and
//! size of each pyramid level. Used by io (which reads them) and by the stages.

/// Pinhole intrinsics in pixels of the depth image (depth and colour are registered).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Intrinsics {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
}

impl Intrinsics {
    /// The Kinect v1 colour camera's nominal intrinsics (DESIGN.md, intrinsics rule 5).
    pub const KINECT_V1: Intrinsics = Intrinsics {
        fx: 525.0,
        fy: 525.0,
        cx: 319.5,
        cy: 239.5,
    };

    /// Parses `fx,fy,cx,cy` (comma- or space-separated, four positive finite numbers).
    pub fn parse(text: &str) -> std::result::Result<Intrinsics, String> {
        let v: Vec<f64> = text
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(|s| {
                s.parse::<f64>()
                    .map_err(|_| format!("'{s}' is not a number"))
            })
            .collect::<std::result::Result<_, _>>()?;
        if v.len() != 4 {
            return Err(format!("expected 4 numbers fx,fy,cx,cy, got {}", v.len()));
        }
        if v.iter().any(|x| !x.is_finite()) || v[0] <= 0.0 || v[1] <= 0.0 {
            return Err("expected finite numbers with fx > 0 and fy > 0".into());
        }
        Ok(Intrinsics {
            fx: v[0],
            fy: v[1],
            cx: v[2],
            cy: v[3],
        })
    }
}

/// A colour camera's lens distortion against the pinhole of its [`Intrinsics`]: the
/// Brown-Conrady model in OpenCV's order (TUM's d0..d4), on normalised image coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// From `[k1, k2, p1, p2, k3]`; `None` when all are zero (a pinhole camera).
    pub fn from_coefficients(c: [f64; 5]) -> Option<Distortion> {
        let [k1, k2, p1, p2, k3] = c;
        (c.iter().any(|&v| v != 0.0)).then_some(Distortion { k1, k2, p1, p2, k3 })
    }

    /// Whether this lens can be undone over a `w` x `h` image with intrinsics `k`: its radial
    /// mapping must keep growing out to the image's corners (else it folds the image over
    /// itself), and it must see at least half of the pinhole's pixels. Err says why not.
    pub fn check(&self, k: &Intrinsics, w: u32, h: u32) -> std::result::Result<(), String> {
        let corner = |x: f64, y: f64| ((x - k.cx) / k.fx).hypot((y - k.cy) / k.fy);
        let (wl, hl) = ((w - 1) as f64, (h - 1) as f64);
        let r_max = [(0.0, 0.0), (wl, 0.0), (0.0, hl), (wl, hl)]
            .iter()
            .map(|&(x, y)| corner(x, y))
            .fold(0.0, f64::max);
        for i in 0..=1000 {
            let r2 = (r_max * i as f64 / 1000.0).powi(2);
            let slope = 1.0 + r2 * (3.0 * self.k1 + r2 * (5.0 * self.k2 + r2 * 7.0 * self.k3));
            if slope <= 0.0 {
                return Err(format!(
                    "it folds the image over itself at {:.0} % of the corner radius",
                    100.0 * i as f64 / 1000.0
                ));
            }
        }
        let seen = (0..h)
            .flat_map(|y| (0..w).map(move |x| (x, y)))
            .filter(|&(x, y)| {
                let (u, v) = self.distort_pixel(k, x as f64, y as f64);
                (0.0..=wl).contains(&u) && (0.0..=hl).contains(&v)
            })
            .count();
        let share = seen as f64 / (w * h) as f64;
        if share < 0.5 {
            return Err(format!(
                "it sees only {:.0} % of the image (at least 50 % expected)",
                100.0 * share
            ));
        }
        Ok(())
    }

    /// Where the lens images pixel (x, y) of the pinhole camera `k` (in pixels of the image it
    /// takes).
    pub fn distort_pixel(&self, k: &Intrinsics, x: f64, y: f64) -> (f64, f64) {
        let (u, v) = self.distort((x - k.cx) / k.fx, (y - k.cy) / k.fy);
        (k.fx * u + k.cx, k.fy * v + k.cy)
    }

    /// Where the lens images the normalised pinhole point (x, y) = (X / Z, Y / Z).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }
}

/// The intrinsics of pyramid level `level` (each level halves the image; pixel centres at
/// half-integers map as (c + 0.5) / 2 - 0.5).
pub fn level_intrinsics(k: &Intrinsics, level: u32) -> Intrinsics {
    let s = 0.5f64.powi(level as i32);
    Intrinsics {
        fx: k.fx * s,
        fy: k.fy * s,
        cx: (k.cx + 0.5) * s - 0.5,
        cy: (k.cy + 0.5) * s - 0.5,
    }
}

/// The size of pyramid level `level` of a `width` x `height` image (halved, rounded down).
pub fn level_size(width: u32, height: u32, level: u32) -> (u32, u32) {
    ((width >> level).max(1), (height >> level).max(1))
}

//! What an environment looks like at its current state, as plain geometry: rounded line
//! segments (capsules) in the world's x–z plane plus the ground line. The `delayrl render`
//! command turns a sequence of these into an SVG; envs that can be drawn return one from
//! [`crate::Env::figure`].

/// A capsule: the segment a–b thickened by `radius` (a point when a = b), world metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Limb {
    /// One end of the segment, world (x, z) (m).
    pub a: [f64; 2],
    /// The other end, world (x, z) (m); equal to `a` for a ball (e.g. the compass gait's hip).
    pub b: [f64; 2],
    /// Thickness radius (m).
    pub radius: f64,
    /// Which part it belongs to, for colouring: the trunk, the right/first leg, the left/second.
    pub part: Part,
}

/// The part of the robot a limb belongs to, for colouring.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// The body (trunk, torso, the compass gait's hip mass).
    Trunk,
    /// The right, first or only leg (the back leg of HalfCheetah).
    Right,
    /// The left or second leg (the front leg of HalfCheetah).
    Left,
}

/// The scene at one instant.
#[derive(Clone, Debug, PartialEq)]
pub struct Figure {
    /// Every capsule of the robot, in world coordinates.
    pub limbs: Vec<Limb>,
    /// The ground: the line through `ground_point` descending at `ground_slope` rad towards +x.
    pub ground_point: [f64; 2],
    /// Downhill angle of the ground towards +x (rad); 0 for a flat floor.
    pub ground_slope: f64,
    /// Seconds of simulated time per environment step, if the env's step is a fixed time.
    pub seconds_per_step: Option<f64>,
}

impl Figure {
    /// Bounding box (x_min, z_min, x_max, z_max) of the limbs.
    pub fn bounds(&self) -> [f64; 4] {
        let mut b = [
            f64::INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ];
        for limb in &self.limbs {
            for p in [limb.a, limb.b] {
                b[0] = b[0].min(p[0] - limb.radius);
                b[1] = b[1].min(p[1] - limb.radius);
                b[2] = b[2].max(p[0] + limb.radius);
                b[3] = b[3].max(p[1] + limb.radius);
            }
        }
        b
    }

    /// Height of the ground at x.
    pub fn ground_height(&self, x: f64) -> f64 {
        self.ground_point[1] - (x - self.ground_point[0]) * self.ground_slope.tan()
    }
}

//! Husky kinematics (unicycle / skid-steer) and a pure-pursuit path follower (SPEC §2).

use super::{Pose, RobotConfig, wrap_angle};

/// Kinematic state: pose plus the current linear and angular velocities.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HuskyState {
    /// Current pose.
    pub pose: Pose,
    /// Linear velocity, m/s (positive forwards).
    pub v: f32,
    /// Angular velocity ω, rad/s (positive counter-clockwise).
    pub w: f32,
}

impl HuskyState {
    /// At rest at `pose`.
    pub fn at(pose: Pose) -> Self {
        HuskyState { pose, v: 0.0, w: 0.0 }
    }

    /// Integrate one control period `dt` towards the commanded (v, ω), with |v| ≤ v_max,
    /// |ω| ≤ ω_max and |a| ≤ a_max (the angular rate is limited, not its acceleration).
    pub fn step(&mut self, cmd_v: f32, cmd_w: f32, dt: f32, cfg: &RobotConfig) {
        let target_v = cmd_v.clamp(-cfg.max_speed, cfg.max_speed);
        let dv = (target_v - self.v).clamp(-cfg.max_accel * dt, cfg.max_accel * dt);
        self.v += dv;
        self.w = cmd_w.clamp(-cfg.max_yaw_rate, cfg.max_yaw_rate);
        // Midpoint integration of the unicycle model.
        let yaw_mid = self.pose.yaw + 0.5 * self.w * dt;
        self.pose.x += self.v * yaw_mid.cos() * dt;
        self.pose.y += self.v * yaw_mid.sin() * dt;
        self.pose.yaw = wrap_angle(self.pose.yaw + self.w * dt);
    }
}

/// Pure pursuit over a polyline: steer towards the point one lookahead ahead on the path,
/// turning in place when it is far off the heading, slowing down to stop at the end.
#[derive(Clone, Debug)]
pub struct PurePursuit {
    path: Vec<[f32; 2]>,
    /// Index of the path segment the robot is on.
    seg: usize,
    /// Distance from the path's end within which the goal counts as reached, metres (default 0.1).
    pub goal_tolerance: f32,
}

impl PurePursuit {
    /// A follower of the polyline `path`, starting on its first segment; panics if `path` is empty.
    pub fn new(path: Vec<[f32; 2]>) -> Self {
        assert!(!path.is_empty());
        PurePursuit { path, seg: 0, goal_tolerance: 0.1 }
    }

    /// The last point of the path.
    pub fn goal(&self) -> [f32; 2] {
        *self.path.last().unwrap()
    }

    /// Whether the robot has reached the end of the path.
    pub fn done(&self, s: &HuskyState) -> bool {
        let g = self.goal();
        self.seg + 2 >= self.path.len() && dist(g, [s.pose.x, s.pose.y]) <= self.goal_tolerance
    }

    /// The (v, ω) command for the current state.
    pub fn command(&mut self, s: &HuskyState, cfg: &RobotConfig) -> (f32, f32) {
        let p = [s.pose.x, s.pose.y];
        // Advance along the path past segments whose end is already behind the robot.
        while self.seg + 1 < self.path.len() {
            let (a, b) = (self.path[self.seg], self.path[(self.seg + 1).min(self.path.len() - 1)]);
            let ab = [b[0] - a[0], b[1] - a[1]];
            let len2 = ab[0] * ab[0] + ab[1] * ab[1];
            let t = if len2 > 0.0 { ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / len2 } else { 1.0 };
            if t >= 1.0 && self.seg + 2 < self.path.len() || len2 == 0.0 && self.seg + 2 < self.path.len() {
                self.seg += 1;
            } else {
                break;
            }
        }
        let target = self.lookahead_point(p, cfg.lookahead);
        let to_goal = dist(p, self.goal());
        let heading = (target[1] - p[1]).atan2(target[0] - p[0]);
        let err = wrap_angle(heading - s.pose.yaw);
        let ld = dist(p, target).max(1e-3);
        if to_goal <= self.goal_tolerance {
            return (0.0, 0.0);
        }
        if err.abs() > std::f32::consts::FRAC_PI_3 {
            // Far off heading: turn in place.
            return (0.0, cfg.max_yaw_rate * err.signum());
        }
        // Stop within the goal: v ≤ √(2·a·d) so braking at max_accel ends at the goal.
        let v = cfg.max_speed.min((2.0 * cfg.max_accel * to_goal).sqrt()).min(to_goal * cfg.control_hz);
        let curvature = 2.0 * err.sin() / ld;
        let mut w = v * curvature;
        let mut v = v;
        if w.abs() > cfg.max_yaw_rate {
            // Keep the curvature, slow down.
            v *= cfg.max_yaw_rate / w.abs();
            w = cfg.max_yaw_rate * w.signum();
        }
        (v, w)
    }

    fn lookahead_point(&self, p: [f32; 2], ld: f32) -> [f32; 2] {
        for k in self.seg..self.path.len().saturating_sub(1) {
            let (a, b) = (self.path[k], self.path[k + 1]);
            // Furthest intersection of the circle (p, ld) with segment a→b.
            let d = [b[0] - a[0], b[1] - a[1]];
            let f = [a[0] - p[0], a[1] - p[1]];
            let aa = d[0] * d[0] + d[1] * d[1];
            if aa == 0.0 {
                continue;
            }
            let bb = 2.0 * (f[0] * d[0] + f[1] * d[1]);
            let cc = f[0] * f[0] + f[1] * f[1] - ld * ld;
            let disc = bb * bb - 4.0 * aa * cc;
            if disc >= 0.0 {
                let t = (-bb + disc.sqrt()) / (2.0 * aa);
                if (0.0..=1.0).contains(&t) {
                    return [a[0] + t * d[0], a[1] + t * d[1]];
                }
            }
        }
        self.goal()
    }
}

/// Euclidean distance between two points of the plane, metres.
pub fn dist(a: [f32; 2], b: [f32; 2]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

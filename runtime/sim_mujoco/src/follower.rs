//! Velocity follower: turns the path planner's goal poses into (vx, vy, yaw-rate) commands for a
//! velocity-commanded walking policy — pure pursuit of a lookahead point on the goal polyline, within the
//! policy's command limits, then a holonomic final approach and heading alignment.

/// Tuning and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FollowerConfig {
    /// Command limits (vx forward, vy lateral, wz), symmetric. Default: the real-robot deploy caps of the
    /// released walking policy (unitree_rl_gym deploy_real `max_cmd` 0.8, 0.5, 1.57), with vx capped at 0.5 m/s,
    /// the speed the reference run validated.
    pub max_vx: f64,
    pub max_vy: f64,
    pub max_wz: f64,
    /// Slowest backward speed allowed (the policy tracks −0.3 m/s as −0.26).
    pub min_vx: f64,
    /// Lookahead distance of pure pursuit, m.
    pub lookahead_m: f64,
    /// An intermediate goal counts as passed within this distance, m.
    pub pass_radius_m: f64,
    /// Position tolerance of the final goal, m: inside it only the heading is corrected.
    pub arrive_radius_m: f64,
    /// Heading tolerance of the final goal, rad.
    pub arrive_yaw_rad: f64,
    /// Proportional gains of the final approach (1/s).
    pub k_pos: f64,
    pub k_yaw: f64,
    /// Beyond this bearing to the lookahead point the robot turns in place first, rad.
    pub turn_in_place_rad: f64,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        FollowerConfig {
            max_vx: 0.5,
            max_vy: 0.3,
            max_wz: 1.0,
            min_vx: -0.3,
            lookahead_m: 0.6,
            pass_radius_m: 0.35,
            arrive_radius_m: 0.1,
            arrive_yaw_rad: 0.15,
            k_pos: 1.0,
            k_yaw: 1.5,
            turn_in_place_rad: 1.0,
        }
    }
}

/// Follows a list of goal poses (x, y, yaw in the world frame), the last of which is the target.
#[derive(Debug, Clone)]
pub struct VelocityFollower {
    cfg: FollowerConfig,
    goals: Vec<[f64; 3]>,
    next: usize,
    /// Segment start: where the robot was when the current goal became active.
    anchor: [f64; 2],
}

fn wrap_pi(a: f64) -> f64 {
    let t = (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI);
    t - std::f64::consts::PI
}

impl VelocityFollower {
    /// A follower of `goals`, starting from `start` (x, y, yaw).
    pub fn new(cfg: FollowerConfig, goals: &[[f64; 3]], start: [f64; 3]) -> Self {
        VelocityFollower {
            cfg,
            goals: goals.to_vec(),
            next: 0,
            anchor: [start[0], start[1]],
        }
    }

    /// Replace the goals (a new plan), keeping the configuration.
    pub fn set_goals(&mut self, goals: &[[f64; 3]], pose: [f64; 3]) {
        self.goals.clear();
        self.goals.extend_from_slice(goals);
        self.next = 0;
        self.anchor = [pose[0], pose[1]];
    }

    /// Index of the goal being pursued.
    pub fn current_goal(&self) -> usize {
        self.next
    }

    /// Distance (m) from `pose` to the final goal; `None` without goals.
    pub fn distance_to_target(&self, pose: [f64; 3]) -> Option<f64> {
        let g = self.goals.last()?;
        Some((g[0] - pose[0]).hypot(g[1] - pose[1]))
    }

    /// True when the final goal is reached in position and heading.
    pub fn arrived(&self, pose: [f64; 3]) -> bool {
        match self.goals.last() {
            Some(g) => {
                (g[0] - pose[0]).hypot(g[1] - pose[1]) <= self.cfg.arrive_radius_m
                    && wrap_pi(g[2] - pose[2]).abs() <= self.cfg.arrive_yaw_rad
            }
            None => true,
        }
    }

    /// The velocity command (vx, vy in the body frame, m/s; wz, rad/s) for the robot at `pose`.
    pub fn command(&mut self, pose: [f64; 3]) -> [f64; 3] {
        let c = self.cfg;
        if self.goals.is_empty() {
            return [0.0; 3];
        }
        let last = self.goals.len() - 1;
        // Pass intermediate goals once close (or once past them along the segment).
        while self.next < last {
            let g = self.goals[self.next];
            let close = (g[0] - pose[0]).hypot(g[1] - pose[1]) <= c.pass_radius_m;
            let seg = [g[0] - self.anchor[0], g[1] - self.anchor[1]];
            let len2 = seg[0] * seg[0] + seg[1] * seg[1];
            let along = ((pose[0] - self.anchor[0]) * seg[0] + (pose[1] - self.anchor[1]) * seg[1])
                / len2.max(1e-9);
            if close || along >= 1.0 {
                self.anchor = [g[0], g[1]];
                self.next += 1;
            } else {
                break;
            }
        }
        let (cy, sy) = (pose[2].cos(), pose[2].sin());
        let to_body = |dx: f64, dy: f64| [cy * dx + sy * dy, -sy * dx + cy * dy];
        let fin = self.goals[last];
        let d_fin = (fin[0] - pose[0]).hypot(fin[1] - pose[1]);

        if self.next == last && d_fin <= c.lookahead_m.max(c.arrive_radius_m) {
            // Final approach: holonomic P control on position, then heading.
            let b = to_body(fin[0] - pose[0], fin[1] - pose[1]);
            let yaw_err = wrap_pi(fin[2] - pose[2]);
            if d_fin <= c.arrive_radius_m {
                let wz = if yaw_err.abs() <= c.arrive_yaw_rad {
                    0.0
                } else {
                    (c.k_yaw * yaw_err).clamp(-c.max_wz, c.max_wz)
                };
                return [0.0, 0.0, wz];
            }
            return [
                (c.k_pos * b[0]).clamp(c.min_vx, c.max_vx),
                (c.k_pos * b[1]).clamp(-c.max_vy, c.max_vy),
                (c.k_yaw * yaw_err).clamp(-c.max_wz, c.max_wz)
                    * (1.0 - d_fin / c.lookahead_m).clamp(0.0, 1.0),
            ];
        }

        // Pure pursuit: the lookahead point on the segment anchor → current goal (clamped to the goal).
        let g = self.goals[self.next];
        let seg = [g[0] - self.anchor[0], g[1] - self.anchor[1]];
        let len = seg[0].hypot(seg[1]);
        let target = if len < 1e-9 {
            [g[0], g[1]]
        } else {
            let u = [seg[0] / len, seg[1] / len];
            let s =
                ((pose[0] - self.anchor[0]) * u[0] + (pose[1] - self.anchor[1]) * u[1]).max(0.0);
            let s_la = (s + c.lookahead_m).min(len);
            let p = [self.anchor[0] + u[0] * s_la, self.anchor[1] + u[1] * s_la];
            // Off the path by more than the lookahead: aim at the goal directly.
            if (p[0] - pose[0]).hypot(p[1] - pose[1]) > 2.0 * c.lookahead_m {
                [g[0], g[1]]
            } else {
                p
            }
        };
        let b = to_body(target[0] - pose[0], target[1] - pose[1]);
        let l = b[0].hypot(b[1]).max(1e-6);
        let alpha = b[1].atan2(b[0]);
        if alpha.abs() > c.turn_in_place_rad {
            return [0.0, 0.0, alpha.signum() * c.max_wz];
        }
        // Pure pursuit curvature κ = 2 sin α / L; wz = κ vx, capped (slowing down if the turn is too tight).
        let kappa = 2.0 * alpha.sin() / l;
        let mut vx = c.max_vx;
        if (kappa * vx).abs() > c.max_wz {
            vx = c.max_wz / kappa.abs();
        }
        [vx, 0.0, (kappa * vx).clamp(-c.max_wz, c.max_wz)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Integrate a perfect velocity-tracking robot (unicycle + lateral) under the follower.
    fn simulate(goals: &[[f64; 3]], start: [f64; 3], seconds: f64) -> ([f64; 3], f64) {
        let mut f = VelocityFollower::new(FollowerConfig::default(), goals, start);
        let mut p = start;
        let dt = 0.02;
        let mut max_cmd: f64 = 0.0;
        for _ in 0..(seconds / dt) as usize {
            let [vx, vy, wz] = f.command(p);
            max_cmd = max_cmd
                .max(vx.abs() / 0.5)
                .max(vy.abs() / 0.3)
                .max(wz.abs() / 1.0);
            let (c, s) = (p[2].cos(), p[2].sin());
            p[0] += (c * vx - s * vy) * dt;
            p[1] += (s * vx + c * vy) * dt;
            p[2] = wrap_pi(p[2] + wz * dt);
        }
        (p, max_cmd)
    }

    #[test]
    fn an_ideal_robot_reaches_a_straight_goal_and_stops() {
        let (p, max_cmd) = simulate(&[[1.5, 0.0, 0.0], [3.0, 0.0, 0.0]], [0.0, 0.0, 0.0], 12.0);
        assert!((p[0] - 3.0).hypot(p[1]) < 0.1, "{p:?}");
        assert!(max_cmd <= 1.0 + 1e-12, "commands stay within limits");
    }

    #[test]
    fn an_ideal_robot_reaches_a_goal_behind_it_with_the_goal_heading() {
        let (p, _) = simulate(&[[-2.0, 1.0, 1.5]], [0.0, 0.0, 0.0], 25.0);
        assert!((p[0] + 2.0).hypot(p[1] - 1.0) < 0.1, "{p:?}");
        assert!(wrap_pi(p[2] - 1.5).abs() < 0.16, "{p:?}");
    }

    #[test]
    fn pure_pursuit_turns_toward_a_goal_on_the_left() {
        let mut f = VelocityFollower::new(
            FollowerConfig::default(),
            &[[2.0, 2.0, 0.0], [4.0, 4.0, 0.0]],
            [0.0, 0.0, 0.5],
        );
        let [vx, vy, wz] = f.command([0.0, 0.0, 0.5]);
        assert!(vx > 0.0 && vy == 0.0 && wz > 0.0, "{vx} {vy} {wz}");
    }

    #[test]
    fn no_goals_means_standing_still() {
        let mut f = VelocityFollower::new(FollowerConfig::default(), &[], [0.0; 3]);
        assert_eq!(f.command([1.0, 2.0, 0.3]), [0.0; 3]);
        assert!(f.arrived([1.0, 2.0, 0.3]));
    }
}

//! Whether the robot's hands hold the perceived object, and where a held object is while the camera does not see
//! it.
//!
//! A carried box sits under the head camera's field or so close that its tags leave the image, and the hands
//! hide its faces: detection alone would lose it for the whole carry, and with it the planner's "held" rule. The
//! hands, though, are measured (the robot's kinematics from its encoders): when both palms lie on opposite
//! faces of the perceived box it is gripped, and from then on it moves with the hands; gripped and off the floor,
//! it is held (lifted). [`HandHold`] records the box's pose in the hands' frame whenever a detection confirms the grip, and
//! moves the last confirmed pose with the hands while no detection arrives. It lets go when a palm leaves its
//! face (the release opens the hands) or when a detection shows the box elsewhere than between the palms.
//!
//! This is an inference from two measurements (the last image and the joints), not a contact sensor: a box that
//! slips in the palms while unseen is reported where the grip put it until the next detection.
use glam::{DMat3, DQuat, DVec3};

/// Tolerances, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldConfig {
    /// A palm is on a face when its site lies between `face_in_m` inside and `face_out_m` outside the face (the
    /// palm site is on the hand's axis, about a hand's radius, 0.035 m, off its surface) …
    pub face_in_m: f64,
    pub face_out_m: f64,
    /// … and within the face's extent plus this margin.
    pub face_margin_m: f64,
    /// Off the floor (a grip that lifted it): the object's lowest corner at least this high, m.
    pub off_floor_m: f64,
}

impl Default for HoldConfig {
    fn default() -> Self {
        Self {
            face_in_m: 0.03,
            face_out_m: 0.08,
            face_margin_m: 0.03,
            off_floor_m: 0.015,
        }
    }
}

/// Where the palms are against a box: on which faces (left palm, right palm), and whether they are opposite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Grip {
    pub left_on_face: bool,
    pub right_on_face: bool,
    /// Both palms on the two faces of one horizontal axis of the box, one on each.
    pub opposite: bool,
}

/// The palms `[left, right]` against a box at `pos`/`quat` with `half` extents.
pub fn grip(cfg: &HoldConfig, pos: DVec3, quat: DQuat, half: DVec3, palms: [DVec3; 2]) -> Grip {
    let r = DMat3::from_quat(quat.normalize());
    let local = palms.map(|p| r.transpose() * (p - pos));
    // On the face of axis k (0 or 1) at side sign(l_k); the other coordinates inside the face.
    let on = |l: DVec3, k: usize| -> Option<f64> {
        let o = 1 - k;
        let out = l[k].abs() - half[k];
        let inside =
            l[o].abs() <= half[o] + cfg.face_margin_m && l.z.abs() <= half.z + cfg.face_margin_m;
        (out >= -cfg.face_in_m && out <= cfg.face_out_m && inside).then_some(l[k].signum())
    };
    let mut g = Grip::default();
    for k in 0..2 {
        let (a, b) = (on(local[0], k), on(local[1], k));
        g.left_on_face |= a.is_some();
        g.right_on_face |= b.is_some();
        if let (Some(sa), Some(sb)) = (a, b) {
            g.opposite |= sa != sb;
        }
    }
    g
}

/// Height of the box's lowest corner, m.
pub fn lowest_corner_z(pos: DVec3, quat: DQuat, half: DVec3) -> f64 {
    let r = DMat3::from_quat(quat.normalize());
    // The lowest corner is the centre minus the half extents projected on the vertical.
    let up = r.transpose() * DVec3::Z;
    pos.z - (half.x * up.x.abs() + half.y * up.y.abs() + half.z * up.z.abs())
}

/// The frame the hands carry an object in: origin between the palms, x along the robot's heading (yaw).
pub fn hands_frame(palms: [DVec3; 2], heading_yaw: f64) -> (DVec3, DQuat) {
    (
        0.5 * (palms[0] + palms[1]),
        DQuat::from_rotation_z(heading_yaw),
    )
}

/// Counts a perception process reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct HoldCounts {
    /// Grips recognised (held from then on).
    pub grips: u64,
    /// Let go: a palm left its face, or a detection put the box elsewhere.
    pub releases: u64,
}

/// The held state of one object.
#[derive(Debug, Clone, Default)]
pub struct HandHold {
    pub cfg: HoldConfig,
    /// The object's pose in the hands' frame, as the last detection with the grip made put it.
    held: Option<(DVec3, DQuat)>,
    /// Where the hands let go of an object they carried unseen (taken once by [`HandHold::take_released`]).
    released_at: Option<(DVec3, DQuat)>,
    pub counts: HoldCounts,
}

impl HandHold {
    pub fn new(cfg: HoldConfig) -> Self {
        Self {
            cfg,
            held: None,
            released_at: None,
            counts: HoldCounts::default(),
        }
    }

    pub fn held(&self) -> bool {
        self.held.is_some()
    }

    /// A grip on the last known pose of an object that is not held (no detection needed: the hands that close on
    /// it hide it from the camera): true when both palms are on its opposite faces — from then on it moves with
    /// the hands.
    pub fn try_grip(
        &mut self,
        palms: [DVec3; 2],
        heading_yaw: f64,
        half: DVec3,
        pose: (DVec3, DQuat),
    ) -> bool {
        if self.held.is_some() || !grip(&self.cfg, pose.0, pose.1, half, palms).opposite {
            return false;
        }
        let (o, r) = hands_frame(palms, heading_yaw);
        let inv = r.inverse();
        self.held = Some((inv * (pose.0 - o), (inv * pose.1).normalize()));
        self.counts.grips += 1;
        true
    }

    /// Whether a held object at `pose` is off the floor (lifted), not only gripped.
    pub fn lifted(&self, half: DVec3, pose: (DVec3, DQuat)) -> bool {
        self.held.is_some() && lowest_corner_z(pose.0, pose.1, half) >= self.cfg.off_floor_m
    }

    /// The pose at which the hands last let go of an object they carried unseen, once.
    pub fn take_released(&mut self) -> Option<(DVec3, DQuat)> {
        self.released_at.take()
    }

    /// One step: the palms now, the robot's heading, the object's size, and a fresh detection of its pose if the
    /// camera just saw it. Returns the pose of a gripped object (the detection's, or the hands' prediction while
    /// unseen); `None` when the object is not gripped.
    pub fn update(
        &mut self,
        palms: [DVec3; 2],
        heading_yaw: f64,
        half: DVec3,
        seen: Option<(DVec3, DQuat)>,
    ) -> Option<(DVec3, DQuat)> {
        let (o, r) = hands_frame(palms, heading_yaw);
        let cfg = self.cfg;
        let holds = |p: DVec3, q: DQuat| grip(&cfg, p, q, half, palms).opposite;
        match (self.held, seen) {
            (_, Some((p, q))) => {
                if holds(p, q) {
                    if self.held.is_none() {
                        self.counts.grips += 1;
                    }
                    let inv = r.inverse();
                    self.held = Some((inv * (p - o), (inv * q).normalize()));
                    Some((p, q))
                } else {
                    if self.held.is_some() {
                        self.counts.releases += 1;
                    }
                    self.held = None;
                    None
                }
            }
            (Some((lp, lq)), None) => {
                let (p, q) = (o + r * lp, (r * lq).normalize());
                // The grip is judged on the moved pose: the palms opening for the release leave its faces.
                if grip(&cfg, p, q, half, palms).opposite {
                    Some((p, q))
                } else {
                    self.counts.releases += 1;
                    self.held = None;
                    // Let go here: the box stays where the hands left it.
                    self.released_at = Some((p, q));
                    None
                }
            }
            (None, None) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const HALF: DVec3 = DVec3::new(0.2355, 0.2295, 0.204);

    /// Palm sites on the box's ±y faces (a hand's radius outside them), 0.05 m behind its near face and 0.06 m
    /// below its top, for a box at `c` facing +x.
    fn palms_on(c: DVec3) -> [DVec3; 2] {
        let x = c.x - HALF.x + 0.05;
        let z = c.z + HALF.z - 0.06;
        [
            DVec3::new(x, c.y + HALF.y + 0.035, z),
            DVec3::new(x, c.y - HALF.y - 0.035, z),
        ]
    }

    #[test]
    fn palms_on_opposite_faces_grip_the_box_and_one_palm_or_open_hands_do_not() {
        let c = DVec3::new(1.0, 0.0, 0.5);
        let cfg = HoldConfig::default();
        let g = grip(&cfg, c, DQuat::IDENTITY, HALF, palms_on(c));
        assert!(g.left_on_face && g.right_on_face && g.opposite, "{g:?}");
        let mut one = palms_on(c);
        one[1].y -= 0.15;
        let g = grip(&cfg, c, DQuat::IDENTITY, HALF, one);
        assert!(g.left_on_face && !g.right_on_face && !g.opposite, "{g:?}");
        // Turned a quarter about z, the box's other axis takes the palms.
        let q = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let wide = palms_on(c).map(|p| p + DVec3::new(0.0, (p.y - c.y).signum() * 0.006, 0.0));
        assert!(grip(&cfg, c, q, HALF, wide).opposite);
    }

    #[test]
    fn a_box_on_the_floor_between_the_palms_is_gripped_not_lifted_and_one_lifted_is() {
        let mut h = HandHold::new(HoldConfig::default());
        let floor = DVec3::new(1.0, 0.0, HALF.z);
        let seen = (floor, DQuat::IDENTITY);
        assert!(h.update(palms_on(floor), 0.0, HALF, Some(seen)).is_some());
        assert!(h.held() && !h.lifted(HALF, seen), "gripped, on the floor");
        assert_eq!(h.counts.grips, 1);
        let up = floor + DVec3::Z * 0.3;
        let p = h
            .update(palms_on(up), 0.0, HALF, None)
            .expect("moved with the hands");
        assert!((p.0 - up).length() < 1e-9 && h.lifted(HALF, p));
    }

    #[test]
    fn hands_closing_on_a_box_out_of_sight_grip_its_last_known_pose() {
        let mut h = HandHold::new(HoldConfig::default());
        let c = DVec3::new(1.0, 0.0, HALF.z);
        let mut open = palms_on(c);
        open[0].y += 0.1;
        assert!(!h.try_grip(open, 0.0, HALF, (c, DQuat::IDENTITY)));
        assert!(h.try_grip(palms_on(c), 0.0, HALF, (c, DQuat::IDENTITY)));
        assert!(
            !h.try_grip(palms_on(c), 0.0, HALF, (c, DQuat::IDENTITY)),
            "once"
        );
        let up = c + DVec3::Z * 0.25;
        let p = h.update(palms_on(up), 0.0, HALF, None).unwrap();
        assert!((p.0 - up).length() < 1e-9);
    }

    #[test]
    fn a_held_box_unseen_moves_and_turns_with_the_hands_and_stays_where_they_let_go() {
        let mut h = HandHold::new(HoldConfig::default());
        let c = DVec3::new(1.0, 0.0, 0.6);
        h.update(palms_on(c), 0.0, HALF, Some((c, DQuat::IDENTITY)));
        // The robot walks 1.5 m along its heading, then turns 90° in place, the box unseen all along.
        let yaw = std::f64::consts::FRAC_PI_2;
        let rz = DQuat::from_rotation_z(yaw);
        let pivot = DVec3::new(2.5 - 0.5, 0.0, 0.0);
        let moved = palms_on(c + DVec3::X * 1.5).map(|p| pivot + rz * (p - pivot));
        let (p, q) = h.update(moved, yaw, HALF, None).expect("still held");
        let want = pivot + rz * (c + DVec3::X * 1.5 - pivot);
        assert!((p - want).length() < 1e-9, "{p} vs {want}");
        assert!(q.angle_between(rz) < 1e-9);
        // The hands open 0.12 m each: let go, the box stays where it was.
        let open = [
            moved[0] + rz * DVec3::Y * 0.12,
            moved[1] - rz * DVec3::Y * 0.12,
        ];
        assert!(h.update(open, yaw, HALF, None).is_none());
        let (rp, _) = h.take_released().expect("the release pose");
        assert!((rp - want).length() < 1e-9);
        assert!(h.take_released().is_none(), "taken once");
        assert_eq!(h.counts.releases, 1);
    }

    #[test]
    fn a_detection_away_from_the_palms_ends_the_hold() {
        let mut h = HandHold::new(HoldConfig::default());
        let c = DVec3::new(1.0, 0.0, 0.6);
        h.update(palms_on(c), 0.0, HALF, Some((c, DQuat::IDENTITY)));
        let fallen = DVec3::new(1.3, 0.2, HALF.z);
        assert!(h
            .update(palms_on(c), 0.0, HALF, Some((fallen, DQuat::IDENTITY)))
            .is_none());
        assert!(!h.held());
        assert_eq!(h.counts.releases, 1);
    }

    #[test]
    fn the_lowest_corner_of_a_tilted_box_is_lower_than_its_bottom_face_upright() {
        let c = DVec3::new(0.0, 0.0, 0.3);
        assert!((lowest_corner_z(c, DQuat::IDENTITY, HALF) - (0.3 - HALF.z)).abs() < 1e-12);
        let tilted = lowest_corner_z(c, DQuat::from_rotation_y(0.3), HALF);
        let want = 0.3 - (HALF.x * 0.3f64.sin() + HALF.z * 0.3f64.cos());
        assert!((tilted - want).abs() < 1e-12, "{tilted} vs {want}");
    }
}

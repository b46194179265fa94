//! One object's pose over time from single-image estimates: outliers refused, the pose held while the tags are
//! out of sight, and dropped once it is too old.
//!
//! A detection within `max_jump_m` of the tracked pose updates it. One farther away is an outlier unless
//! `confirm` consecutive detections agree with each other (the object was moved while out of sight, or the track
//! started): then the track jumps to it. A new track needs the same `confirm` agreeing detections, so a single
//! wrong decode never becomes an object. Unseen, the pose is reported with its age until `hold_s`, then not at
//! all.
use glam::{DQuat, DVec3};

/// Tunables, s and m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackConfig {
    /// Farthest a detection may lie from the tracked pose and still update it, m.
    pub max_jump_m: f64,
    /// Agreeing detections that start a track or move it past `max_jump_m`.
    pub confirm: u32,
    /// How long the last pose is reported while no detection arrives, s.
    pub hold_s: f64,
    /// Weight of a new detection in the tracked position and orientation (1 = no smoothing).
    pub gain: f64,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            // A carried box moves ≤ 0.5 m/s; detections arrive at ≥ 5 Hz: ≤ 0.1 m apart.
            max_jump_m: 0.15,
            confirm: 3,
            hold_s: 2.0,
            gain: 0.7,
        }
    }
}

/// What the track reports at a time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub pos: DVec3,
    pub quat: DQuat,
    /// Since the last accepted detection, s.
    pub age_s: f64,
}

/// Counts a perception process reports.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackCounts {
    pub accepted: u64,
    /// Detections refused as outliers (far from the track, not confirmed).
    pub outliers: u64,
    /// Times the track was dropped for age.
    pub dropped: u64,
}

#[derive(Debug, Clone, Copy)]
struct Pose {
    pos: DVec3,
    quat: DQuat,
}

/// One object's track.
#[derive(Debug, Clone)]
pub struct ObjectTrack {
    cfg: TrackConfig,
    pose: Option<Pose>,
    last_accepted_s: f64,
    /// Consecutive detections that disagree with the track but agree with each other.
    candidate: Option<(Pose, u32)>,
    pub counts: TrackCounts,
}

impl ObjectTrack {
    pub fn new(cfg: TrackConfig) -> Self {
        Self {
            cfg,
            pose: None,
            last_accepted_s: f64::NEG_INFINITY,
            candidate: None,
            counts: TrackCounts::default(),
        }
    }

    /// A detection (the object's pose from one image) at time `t`, s. Non-finite poses are refused.
    pub fn detected(&mut self, t: f64, pos: DVec3, quat: DQuat) {
        if !pos.is_finite() || !quat.is_finite() {
            self.counts.outliers += 1;
            return;
        }
        self.expire(t);
        let det = Pose {
            pos,
            quat: quat.normalize(),
        };
        match self.pose {
            Some(p) if (p.pos - det.pos).length() <= self.cfg.max_jump_m => {
                let g = self.cfg.gain;
                self.pose = Some(Pose {
                    pos: p.pos.lerp(det.pos, g),
                    quat: nearest(p.quat, det.quat).slerp(det.quat, g).normalize(),
                });
                self.accept(t);
            }
            _ => {
                let n = match self.candidate {
                    Some((c, n)) if (c.pos - det.pos).length() <= self.cfg.max_jump_m => n + 1,
                    _ => 1,
                };
                if n >= self.cfg.confirm {
                    self.pose = Some(det);
                    self.accept(t);
                } else {
                    self.candidate = Some((det, n));
                    // Refused for now; counted as an outlier only where a track exists to disagree with.
                    if self.pose.is_some() {
                        self.counts.outliers += 1;
                    }
                }
            }
        }
    }

    /// The object's pose known at `t` otherwise than from an image (the hands that carried it let go there): the
    /// track continues from it, as from a detection.
    pub fn place(&mut self, t: f64, pos: DVec3, quat: DQuat) {
        if !pos.is_finite() || !quat.is_finite() {
            return;
        }
        self.pose = Some(Pose {
            pos,
            quat: quat.normalize(),
        });
        self.last_accepted_s = t;
        self.candidate = None;
    }

    /// Moves the tracked pose without a detection, keeping its age (a held object carried by the hands): later
    /// detections are judged against where the object now is.
    pub fn move_to(&mut self, pos: DVec3, quat: DQuat) {
        if let (Some(p), true) = (self.pose.as_mut(), pos.is_finite() && quat.is_finite()) {
            p.pos = pos;
            p.quat = quat.normalize();
        }
    }

    /// Time of the last accepted detection (or placement), s.
    pub fn last_seen_s(&self) -> f64 {
        self.last_accepted_s
    }

    fn accept(&mut self, t: f64) {
        self.last_accepted_s = t;
        self.candidate = None;
        self.counts.accepted += 1;
    }

    fn expire(&mut self, t: f64) {
        if self.pose.is_some() && t - self.last_accepted_s > self.cfg.hold_s {
            self.pose = None;
            self.counts.dropped += 1;
        }
    }

    /// The pose to report at `t`, s: `None` before a track is confirmed and once the last detection is older than
    /// `hold_s`.
    pub fn estimate(&mut self, t: f64) -> Option<Estimate> {
        self.expire(t);
        self.pose.map(|p| Estimate {
            pos: p.pos,
            quat: p.quat,
            age_s: (t - self.last_accepted_s).max(0.0),
        })
    }
}

/// `q` or `−q`, whichever is nearer `to` (the same rotation; the short way for slerp).
fn nearest(q: DQuat, to: DQuat) -> DQuat {
    if q.dot(to) < 0.0 {
        -q
    } else {
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> DVec3 {
        DVec3::new(x, 0.0, 0.2)
    }

    #[test]
    fn a_track_starts_only_after_agreeing_detections() {
        let mut t = ObjectTrack::new(TrackConfig::default());
        t.detected(0.0, at(1.0), DQuat::IDENTITY);
        t.detected(0.1, at(1.01), DQuat::IDENTITY);
        assert!(t.estimate(0.1).is_none(), "two detections are not a track");
        t.detected(0.2, at(1.0), DQuat::IDENTITY);
        let e = t.estimate(0.2).expect("three agreeing detections start it");
        assert!((e.pos - at(1.0)).length() < 0.02 && e.age_s == 0.0);
    }

    #[test]
    fn a_single_far_detection_is_refused_and_counted() {
        let mut t = ObjectTrack::new(TrackConfig::default());
        for i in 0..3 {
            t.detected(i as f64 * 0.1, at(1.0), DQuat::IDENTITY);
        }
        t.detected(0.3, at(3.0), DQuat::IDENTITY);
        t.detected(0.4, at(1.0), DQuat::IDENTITY);
        let e = t.estimate(0.4).unwrap();
        assert!((e.pos - at(1.0)).length() < 1e-9, "{:?}", e.pos);
        assert_eq!(t.counts.outliers, 1);
    }

    #[test]
    fn an_object_moved_out_of_sight_is_followed_once_confirmed() {
        let mut t = ObjectTrack::new(TrackConfig::default());
        for i in 0..3 {
            t.detected(i as f64 * 0.1, at(1.0), DQuat::IDENTITY);
        }
        for i in 0..3 {
            t.detected(1.0 + i as f64 * 0.1, at(2.0), DQuat::IDENTITY);
        }
        assert!((t.estimate(1.2).unwrap().pos - at(2.0)).length() < 1e-9);
    }

    #[test]
    fn an_unseen_object_is_held_with_its_age_then_dropped() {
        let mut t = ObjectTrack::new(TrackConfig::default());
        for i in 0..3 {
            t.detected(i as f64 * 0.1, at(1.0), DQuat::IDENTITY);
        }
        let held = t.estimate(1.7).expect("held while occluded");
        assert!((held.age_s - 1.5).abs() < 1e-9);
        assert!(t.estimate(2.3).is_none(), "older than hold_s: dropped");
        assert_eq!(t.counts.dropped, 1);
        t.detected(2.4, at(1.0), DQuat::IDENTITY);
        assert!(
            t.estimate(2.4).is_none(),
            "a dropped track needs confirming again"
        );
    }

    #[test]
    fn a_non_finite_pose_never_enters_the_track() {
        let mut t = ObjectTrack::new(TrackConfig::default());
        for i in 0..5 {
            t.detected(
                i as f64 * 0.1,
                DVec3::new(f64::NAN, 0.0, 0.0),
                DQuat::IDENTITY,
            );
        }
        assert!(t.estimate(0.5).is_none());
        assert_eq!(t.counts.outliers, 5);
    }

    #[test]
    fn a_track_moved_by_the_hands_keeps_its_age_and_judges_detections_where_the_object_now_is() {
        let mut t = ObjectTrack::new(TrackConfig::default());
        for i in 0..3 {
            t.detected(i as f64 * 0.1, at(1.0), DQuat::IDENTITY);
        }
        t.move_to(at(2.0), DQuat::IDENTITY);
        let e = t.estimate(0.7).unwrap();
        assert!((e.pos - at(2.0)).length() < 1e-12 && (e.age_s - 0.5).abs() < 1e-9);
        // One detection where the hands took it is accepted at once (no confirmation needed).
        t.detected(0.8, at(2.02), DQuat::IDENTITY);
        assert_eq!(t.estimate(0.8).unwrap().age_s, 0.0);
        // Placed by the hands' release: the pose and a fresh age, as from a detection.
        t.place(5.0, at(3.0), DQuat::IDENTITY);
        let e = t.estimate(5.5).expect("placed, not dropped");
        assert!((e.pos - at(3.0)).length() < 1e-12 && (e.age_s - 0.5).abs() < 1e-9);
    }
}

//! `kino keyframes author`: writes the shipped G1 library (`keyframes/g1/*.toml`). It lives here, above both
//! the keyframe library and the retargeter, because the bucket poses are solved with the retargeter's IK.
//!
//! - box: saliency extraction on the real box clip ($KINO_SHARED or ../shared), then labelling by rules on the
//!   object and the hands (printed, and recorded as provenance clip + frame);
//! - bucket: no bucket clip exists, so each pose is solved with the retargeter's IK (kino_retarget) from the
//!   constraints written into its provenance;
//! - locomotion: the default knees-bent pose with the soles on the ground.
use std::path::Path;

use kino_keyframes::bodies::G1Kinematics;
use kino_keyframes::clip::{self, Clip, LoadOptions};
use kino_keyframes::library::{
    box_distance, new_keyframe, to_toml_block, Hand, Keyframe, Library, ObjectFrame, Pose,
    Provenance, Task,
};
use kino_keyframes::saliency::{self, SaliencyParams};
use kino_retarget::glam::{DMat3, DVec3};
use kino_retarget::{IkOptions, IkSolver, Task as IkTask};
use kino_robot::{default_pose, G1Frames, Model, NUM_JOINTS};

/// Why the library could not be authored.
#[derive(Debug, thiserror::Error)]
pub enum AuthorError {
    #[error("{0}")]
    Step(String),
    #[error(transparent)]
    Io(#[from] std::io::Error),
}

/// Names the step that failed, for an `Option` or a `Result`.
trait Ctx<T> {
    fn ctx(self, what: &str) -> Result<T, AuthorError>;
    fn ctx_with(self, what: impl FnOnce() -> String) -> Result<T, AuthorError>;
}

impl<T> Ctx<T> for Option<T> {
    fn ctx(self, what: &str) -> Result<T, AuthorError> {
        self.ok_or_else(|| AuthorError::Step(what.into()))
    }
    fn ctx_with(self, what: impl FnOnce() -> String) -> Result<T, AuthorError> {
        self.ok_or_else(|| AuthorError::Step(what()))
    }
}

impl<T, E: std::fmt::Display> Ctx<T> for Result<T, E> {
    fn ctx(self, what: &str) -> Result<T, AuthorError> {
        self.map_err(|e| AuthorError::Step(format!("{what}: {e}")))
    }
    fn ctx_with(self, what: impl FnOnce() -> String) -> Result<T, AuthorError> {
        self.map_err(|e| AuthorError::Step(format!("{}: {e}", what())))
    }
}

const BOX_CLIP: &str = "g1_omomo_sub3_largebox_003_w_obj.npz";
/// Box bounding box 0.471 × 0.459 × 0.408 m (shared/motions/README.md), centred on the object origin.
const BOX_HALF: [f64; 3] = [0.2355, 0.2295, 0.204];
/// A 10-litre bucket as a box: Ø 0.30 m, 0.34 m tall (our choice; no bucket data is available).
const BUCKET_HALF: [f64; 3] = [0.15, 0.15, 0.17];

fn pose_at(c: &Clip, t: usize) -> Pose {
    Pose {
        root_pos: c.root_pos[t],
        root_quat: c.root_quat[t],
        q: c.q[t],
    }
}

fn header(title: &str) -> String {
    format!(
        "# KINO-RT G1 keyframe library: {title}.\n# Written by keyframes/examples/author_g1_library.rs; names are stable (see README.md).\n\n"
    )
}

/// Standing pose: default joints, root height so the lower sole touches z = 0.
fn stand_pose(fk: &mut G1Kinematics, fr: &G1Frames) -> Pose {
    let q = default_pose();
    let quat = [1.0, 0.0, 0.0, 0.0];
    let z0 = fk.frame_position(fr.left_foot, [0.0, 0.0, 0.0], quat, &q)[2];
    let z1 = fk.frame_position(fr.right_foot, [0.0, 0.0, 0.0], quat, &q)[2];
    Pose {
        root_pos: [0.0, 0.0, -z0.min(z1)],
        root_quat: quat,
        q,
    }
}

fn box_entries(fk: &mut G1Kinematics, fr: &G1Frames) -> Result<Vec<Keyframe>, AuthorError> {
    let path = kino_keyframes::shared_dir().join("motions").join(BOX_CLIP);
    let c = clip::load(&path, &LoadOptions::default()).ctx_with(|| path.display().to_string())?;
    let e = saliency::extract_clip(&c, fk, &SaliencyParams::default()).ctx("box clip saliency")?;
    let o = e.object.as_ref().ctx("box clip has an object")?;
    let obj = c.object.as_ref().ctx("box clip has an object")?;
    let frame_obj = |t: usize| ObjectFrame {
        pos: obj.pos[t],
        quat: obj.quat[t],
        half_extents: BOX_HALF,
    };
    println!(
        "box clip: salient {:?}, object events {:?}, T_o {:?}",
        e.salient, o.events, o.t_o
    );
    let first_event = *o.events.first().ctx("object events")?;
    let last_event = *o.events.last().ctx("object events")?;
    let z = |t: usize| obj.pos[t][2];
    let z_rest = z(0);
    let soles = |fk: &mut G1Kinematics, t: usize| {
        let p = pose_at(&c, t);
        [fr.left_foot, fr.right_foot]
            .map(|f| fk.frame_position(f, p.root_pos, p.root_quat, &p.q)[2])
    };
    let palms = |fk: &mut G1Kinematics, t: usize| {
        let p = pose_at(&c, t);
        let ob = frame_obj(t);
        [fr.left_palm, fr.right_palm]
            .map(|f| box_distance(&ob, fk.frame_position(f, p.root_pos, p.root_quat, &p.q)))
    };

    // Labelling rules (each picks one frame; the salient ones come from the extraction).
    let approach = e.salient[0];
    let pick = *e
        .salient
        .iter()
        .min_by_key(|&&s| s.abs_diff(first_event))
        .ctx("salient")?;
    let lift = *e
        .salient
        .iter()
        .find(|&&s| s > pick && z(s) > z_rest + 0.3)
        .ctx("no salient frame with the box up")?;
    let held: Vec<usize> = (0..c.frames()).filter(|&t| z(t) > z_rest + 0.4).collect();
    let mid = (held[0] + held[held.len() - 1]) / 2;
    let carry = held
        .iter()
        .copied()
        .filter(|&t| soles(fk, t).iter().all(|&s| s.abs() < 0.01))
        .min_by_key(|&t| t.abs_diff(mid))
        .ctx("no double-support frame while carrying")?;
    let place = (last_event..c.frames())
        .find(|&t| (z(t) - z_rest).abs() < 0.003)
        .ctx("box never back down")?;
    let release = (place..c.frames())
        .find(|&t| palms(fk, t).iter().all(|&d| d > 0.015))
        .ctx("hands never leave the box")?;
    println!("labels: approach {approach}, pick {pick}, lift {lift}, carry {carry}, place {place}, release {release}");

    let file = "g1/box.toml";
    let prov = |t: usize| Provenance::Clip {
        clip: BOX_CLIP.into(),
        frame: t,
    };
    let both = [Hand::Left, Hand::Right];
    Ok(vec![
        new_keyframe(
            "approach_box",
            "Stand upright right in front of the box on the floor, facing it, hands free at the sides; the pose to walk to before picking the box up.",
            Task::Box, &["approach"], &[], pose_at(&c, approach), Some(frame_obj(approach)), prov(approach), file,
        ),
        new_keyframe(
            "crouch_to_pick_box",
            "Crouch deeply in front of the box with both hands pressed on its sides, just as it leaves the floor.",
            Task::Box, &["pick"], &both, pose_at(&c, pick), Some(frame_obj(pick)), prov(pick), file,
        ),
        new_keyframe(
            "lift_box",
            "Rise from the crouch holding the box between both hands, bringing it up to chest height.",
            Task::Box, &["lift"], &both, pose_at(&c, lift), Some(frame_obj(lift)), prov(lift), file,
        ),
        new_keyframe(
            "carry_box",
            "Stand upright with both feet on the ground, holding the box at chest height with both hands; the pose to walk with while carrying it.",
            Task::Box, &["carry", "locomotion"], &both, pose_at(&c, carry), Some(frame_obj(carry)), prov(carry), file,
        ),
        new_keyframe(
            "crouch_to_place_box",
            "Crouch and set the box down on the floor in front of you, both hands still on its sides.",
            Task::Box, &["place"], &both, pose_at(&c, place), Some(frame_obj(place)), prov(place), file,
        ),
        new_keyframe(
            "release_box",
            "Let go of the box resting on the floor: hands open and move away from its sides while rising from the crouch.",
            Task::Box, &["release"], &[], pose_at(&c, release), Some(frame_obj(release)), prov(release), file,
        ),
    ])
}

/// Constraint text in the form the library test re-checks: "<frame> at [x, y, z] tol T".
fn at(frame: &str, p: [f64; 3], tol: f64) -> String {
    format!(
        "{frame} at [{:.3}, {:.3}, {:.3}] tol {tol:.3}",
        p[0], p[1], p[2]
    )
}

struct BucketPose<'a> {
    name: &'a str,
    description: &'a str,
    tags: &'a [&'a str],
    held: bool,
    right_palm: [f64; 3],
    bucket_centre: [f64; 3],
}

fn bucket_entries(fk: &mut G1Kinematics, fr: &G1Frames) -> Result<Vec<Keyframe>, AuthorError> {
    let model = Model::g1();
    let mut ik = IkSolver::new(model.clone());
    let stand = stand_pose(fk, fr);
    // Stance of the standing pose (soles, m) — kept in every bucket keyframe.
    let lf = fk.frame_position(fr.left_foot, stand.root_pos, stand.root_quat, &stand.q);
    let rf = fk.frame_position(fr.right_foot, stand.root_pos, stand.root_quat, &stand.q);
    // Bucket on the floor ahead and to the right; the handle's top is 0.02 m above the rim.
    let floor = [0.42, -0.22, BUCKET_HALF[2]];
    let handle = |c: [f64; 3]| [c[0], c[1], c[2] + BUCKET_HALF[2] + 0.04];
    let hanging = |palm: [f64; 3]| [palm[0], palm[1], palm[2] - BUCKET_HALF[2] - 0.04];
    let carry_palm = [0.22, -0.24, 0.60];
    let lift_palm = [0.30, -0.23, 0.62];
    let specs = [
        BucketPose {
            name: "reach_bucket_right_hand",
            description: "Crouch beside the bucket on the floor and grasp its handle with the right hand; the left arm stays relaxed.",
            tags: &["reach", "pick"],
            held: true,
            right_palm: handle(floor),
            bucket_centre: floor,
        },
        BucketPose {
            name: "lift_bucket",
            description: "Stand up holding the bucket by its handle in the right hand, lifting it off the floor.",
            tags: &["lift"],
            held: true,
            right_palm: lift_palm,
            bucket_centre: hanging(lift_palm),
        },
        BucketPose {
            name: "carry_bucket",
            description: "Stand upright with the bucket hanging from the right hand at the side; the pose to walk with while carrying it.",
            tags: &["carry", "locomotion"],
            held: true,
            right_palm: carry_palm,
            bucket_centre: hanging(carry_palm),
        },
        BucketPose {
            name: "place_bucket",
            description: "Crouch and set the bucket down on the floor in front of you, the right hand still on its handle.",
            tags: &["place"],
            held: true,
            right_palm: handle(floor),
            bucket_centre: floor,
        },
        BucketPose {
            name: "release_bucket",
            description: "Let go of the bucket's handle and lift the right hand away from it, the bucket resting on the floor.",
            tags: &["release"],
            held: false,
            right_palm: [floor[0] - 0.10, floor[1], handle(floor)[2] + 0.12],
            bucket_centre: floor,
        },
    ];
    let file = "g1/bucket.toml";
    let mut out = vec![new_keyframe(
        "approach_bucket",
        "Stand upright facing the bucket on the floor, an arm's length away, ready to reach for its handle with the right hand.",
        Task::Bucket,
        &["approach"],
        &[],
        stand.clone(),
        Some(ObjectFrame { pos: floor, quat: [1.0, 0.0, 0.0, 0.0], half_extents: BUCKET_HALF }),
        Provenance::JointSpace {
            constraints: vec![
                "default knees-bent joint pose (BeyondMimic/mjlab default_q)".into(),
                "root height so that the lower sole touches the ground".into(),
                format!("bucket on the floor {:.2} m ahead of the pelvis, {:.2} m to the right", floor[0], -floor[1]),
            ],
        },
        file,
    )];
    let opts = IkOptions {
        max_iter: 300,
        ..IkOptions::default()
    };
    for s in &specs {
        let mut qpos = model.qpos_zero();
        qpos[..3].copy_from_slice(&stand.root_pos);
        qpos[3..7].copy_from_slice(&stand.root_quat);
        qpos[7..].copy_from_slice(&stand.q);
        let flat = DMat3::IDENTITY;
        let tasks = vec![
            IkTask::position(
                "right_palm",
                fr.right_palm,
                DVec3::from_array(s.right_palm),
                DVec3::ONE,
                Some(0.01),
            ),
            IkTask::position(
                "left_foot",
                fr.left_foot,
                DVec3::from_array(lf),
                DVec3::splat(10.0),
                Some(0.005),
            ),
            IkTask::position(
                "right_foot",
                fr.right_foot,
                DVec3::from_array(rf),
                DVec3::splat(10.0),
                Some(0.005),
            ),
            IkTask::orientation("left_foot_flat", fr.left_foot, flat, 5.0, Some(0.05)),
            IkTask::orientation("right_foot_flat", fr.right_foot, flat, 5.0, Some(0.05)),
            // Keep the trunk facing forward (soft).
            IkTask::orientation("pelvis_upright", fr.pelvis, flat, 0.3, None),
        ];
        let report = ik
            .solve(&mut qpos, &tasks, Some(&stand.q), &opts)
            .ctx_with(|| format!("IK for {}", s.name))?;
        println!(
            "{}: IK converged {} in {} iterations: {:?}",
            s.name, report.converged, report.iterations, report.residuals
        );
        if !report.converged {
            return Err(AuthorError::Step(format!(
                "IK for {} did not converge",
                s.name
            )));
        }
        let q: [f64; NUM_JOINTS] = qpos[7..].try_into().ctx("IK joint vector")?;
        let pose = Pose {
            root_pos: [qpos[0], qpos[1], qpos[2]],
            root_quat: [qpos[3], qpos[4], qpos[5], qpos[6]],
            q,
        };
        let constraints = vec![
            at("right_palm", s.right_palm, 0.01),
            at("left_foot", lf, 0.005),
            at("right_foot", rf, 0.005),
            "both soles flat (orientation tol 0.05 rad)".into(),
            "pelvis facing +x (soft)".into(),
            "joint posture pulled towards the default pose".into(),
        ];
        let hands: &[Hand] = if s.held { &[Hand::Right] } else { &[] };
        out.push(new_keyframe(
            s.name,
            s.description,
            Task::Bucket,
            s.tags,
            hands,
            pose,
            Some(ObjectFrame {
                pos: s.bucket_centre,
                quat: [1.0, 0.0, 0.0, 0.0],
                half_extents: BUCKET_HALF,
            }),
            Provenance::Ik { constraints },
            file,
        ));
    }
    Ok(out)
}

fn locomotion_entries(fk: &mut G1Kinematics, fr: &G1Frames) -> Vec<Keyframe> {
    let stand = stand_pose(fk, fr);
    let file = "g1/locomotion.toml";
    let constraints = || Provenance::JointSpace {
        constraints: vec![
            "default knees-bent joint pose (BeyondMimic/mjlab default_q)".into(),
            "root height so that the lower sole touches the ground".into(),
        ],
    };
    vec![
        new_keyframe(
            "stand",
            "Stand still and upright with knees slightly bent, arms relaxed at the sides, hands empty.",
            Task::Any, &["stand"], &[], stand.clone(), None, constraints(), file,
        ),
        new_keyframe(
            "walk_to_location",
            "Walk to a target location on the floor, hands empty; the goal position and heading come from the path planner.",
            Task::Any, &["locomotion"], &[], stand, None, constraints(), file,
        ),
    ]
}

/// Authors the three library files, checks them, and writes them into `out`; returns the number of keyframes.
/// Nothing is written when the library fails its own check.
pub fn author_g1_library(out: &Path) -> Result<usize, AuthorError> {
    let mut fk = G1Kinematics::new();
    let fr = G1Frames::new(fk.model()).ctx("G1 frames")?;
    let files = [
        (
            "locomotion.toml",
            "locomotion (task-independent)",
            locomotion_entries(&mut fk, &fr),
        ),
        (
            "box.toml",
            "two-handed box pick, carry and place",
            box_entries(&mut fk, &fr)?,
        ),
        (
            "bucket.toml",
            "one-handed (right) bucket pick, carry and place",
            bucket_entries(&mut fk, &fr)?,
        ),
    ];
    std::fs::create_dir_all(out)?;
    let mut texts = Vec::new();
    for (name, title, entries) in &files {
        let mut text = header(title);
        for e in entries {
            text.push_str(&to_toml_block(e));
            text.push('\n');
        }
        texts.push((format!("g1/{name}"), text));
    }
    // Check before writing: a library that fails its own check is never shipped.
    let lib = Library::parse_files(texts.iter().map(|(f, t)| (f.as_str(), t.as_str())))
        .ctx("the authored library")?;
    let issues = lib.check();
    for i in &issues {
        eprintln!("{i}");
    }
    if !issues.is_empty() {
        return Err(AuthorError::Step(format!(
            "{} issue(s); nothing written",
            issues.len()
        )));
    }
    for ((name, _, _), (_, text)) in files.iter().zip(&texts) {
        std::fs::write(out.join(name), text)?;
    }
    Ok(lib.entries.len())
}

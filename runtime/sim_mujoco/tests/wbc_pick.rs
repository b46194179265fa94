//! The whole-body keyframe controller in MuJoCo physics, in process and lockstep: the 29-DoF G1 stands in front
//! of the task's box, picks it up by pressing its side faces, lifts it, puts it down and lets go. Every figure is
//! measured from MuJoCo's state (the box pose is the simulator's free joint, written only by its integrator).

use glam::DVec3;
use ipc_schemas::JointCommand;
use kino_robot::Model;
use kino_sim_mujoco::{scenes_dir, Layout, MujocoPlant, PlantOptions, RobotConfig, SceneSpec};
use kino_wbc::controller::{WbcGoal, WbcObject};
use kino_wbc::{KeyframeController, Stage, WbcConfig, WbcInput};

const BOX_HALF: [f64; 3] = [0.2355, 0.2295, 0.204];

fn plant(box_at: [f64; 3]) -> MujocoPlant {
    let robot = kino_rt::paths::shared_dir().join("robots/g1/g1_mjlab_nomesh.xml");
    let scene = SceneSpec::with_robot(scenes_dir().join("g1_box_bucket.xml"), robot);
    let mut p = MujocoPlant::load(&scene, RobotConfig::default(), PlantOptions::default()).unwrap();
    p.place(&Layout {
        robot_pos: [0.0, 0.0, 0.76],
        robot_yaw: 0.0,
        robot_joints: Some(kino_robot::default_pose()),
        object: Some((box_at, 0.0)),
    })
    .unwrap();
    p
}

/// What a run did, from the simulator's state.
#[derive(Debug, Default)]
struct Run {
    box_lift_max: f64,
    pelvis_min: f64,
    tilt_max_deg: f64,
    box_final: DVec3,
    held_after_pick: bool,
    stages: Vec<(Stage, f64)>,
    box_jump_max: f64,
    /// What the backend reported touching the box after the first step (on the floor: the environment only), and
    /// the highest the box was while the backend reported it held by contacts (the arms, nothing but the robot).
    contacts_at_start: u8,
    held_lift_max: f64,
    /// Largest move of any reference joint in the 50 ms after a goal arrived, rad (a stage change moves no target,
    /// so the reference starts each stage where it was). Not measured after a hand-over.
    ref_jump_max: f64,
    /// The same per goal.
    ref_jumps: Vec<f64>,
    /// The box's tilt from upright at the end, degrees.
    box_tilt_final_deg: f64,
}

fn object(p: &MujocoPlant) -> WbcObject {
    let o = p.object_state().unwrap();
    WbcObject {
        pos: DVec3::new(o.pos[0] as f64, o.pos[1] as f64, o.pos[2] as f64),
        quat: [
            o.quat[0] as f64,
            o.quat[1] as f64,
            o.quat[2] as f64,
            o.quat[3] as f64,
        ],
        half_extents: DVec3::from(BOX_HALF),
    }
}

/// `handover`: before the place, the controller is entered again from its own last command, as after a carry
/// (the walking policy hands the robot back with the arms on the grasp's targets).
fn run(box_at: [f64; 3], handover: bool) -> Run {
    let mut p = plant(box_at);
    let mut wbc = KeyframeController::new(Model::g1(), WbcConfig::default()).unwrap();
    let dt = p.timestep();
    let (mut qpos, _) = p.configuration();
    wbc.enter(&qpos, None);
    let z0 = box_at[2];
    let mut r = Run {
        pelvis_min: f64::MAX,
        ..Default::default()
    };
    let stand_q = kino_robot::default_pose();
    let goals = [
        (true, z0, 4.5),        // pick
        (true, z0 + 0.40, 2.5), // lift
        (true, z0, 2.5),        // place
        (false, z0, 2.5),       // release
        (false, z0, 2.0),       // stand
    ];
    let mut gi = 0usize;
    let mut goal = None::<WbcGoal>;
    let mut settle = 0.0;
    let mut prev_box = object(&p).pos;
    let mut cmd = JointCommand::default();
    let steps = (40.0 / dt) as usize;
    // The reference when the last goal arrived, and the ticks since.
    let mut ref_at_goal = *wbc.reference();
    let mut since_goal = usize::MAX;
    for _ in 0..steps {
        let (q_now, dq) = p.configuration();
        qpos = q_now;
        let obj = object(&p);
        // Next goal once the stage's trajectory is done and has settled for 0.5 s.
        let st = wbc.status();
        if goal.is_none()
            || (st.progress >= 1.0 && {
                settle += dt;
                settle > 0.5
            })
        {
            if gi == goals.len() {
                break;
            }
            if gi == 1 {
                r.held_after_pick = st.holding;
            }
            if handover && gi == 2 {
                let (mut t, mut kp) = ([0.0; 29], [0.0; 29]);
                for j in 0..29 {
                    t[j] = f64::from(cmd.q[j]);
                    kp[j] = f64::from(cmd.kp[j]);
                }
                wbc.enter(&qpos, Some((&t, &kp)));
            }
            let (has, oz, d) = goals[gi];
            goal = Some(WbcGoal {
                id: gi as u64 + 1,
                root_pos: DVec3::new(0.0, 0.0, 0.76),
                q: stand_q,
                object_pos: DVec3::new(obj.pos.x, obj.pos.y, oz),
                has_object: has,
                duration_s: d,
            });
            gi += 1;
            settle = 0.0;
            ref_at_goal = *wbc.reference();
            // A hand-over starts the reference from the measured joints; it settles into its tasks from there
            // (0.11 rad of ankle or hip pitch in 10 ms, measured): only stage changes are checked.
            since_goal = if handover && gi == 3 { usize::MAX } else { 0 };
            r.ref_jumps.push(0.0);
        }
        let out = wbc.tick(&WbcInput {
            qpos: &qpos,
            dq: &dq,
            goal: goal.as_ref(),
            object: Some(&obj),
            dt,
        });
        out.write_into(&mut cmd);
        assert!(p.apply_command(&cmd));
        p.step();
        if since_goal < (0.05 / dt) as usize {
            since_goal += 1;
            let now = wbc.reference();
            for j in 7..now.len() {
                let d = (now[j] - ref_at_goal[j]).abs();
                r.ref_jump_max = r.ref_jump_max.max(d);
                if let Some(last) = r.ref_jumps.last_mut() {
                    *last = last.max(d);
                }
            }
        }
        let st = wbc.status();
        if r.stages.last().map(|s| s.0) != Some(st.stage) {
            r.stages.push((st.stage, p.time()));
        }
        let b = object(&p).pos;
        let o = p.object_state().unwrap();
        if p.tick() == 1 {
            r.contacts_at_start = o.contacts;
        }
        if o.attached != 0 {
            r.held_lift_max = r.held_lift_max.max(b.z - z0);
        }
        r.box_jump_max = r.box_jump_max.max((b - prev_box).length());
        prev_box = b;
        r.box_lift_max = r.box_lift_max.max(b.z - z0);
        r.pelvis_min = r.pelvis_min.min(qpos[2]);
        let (_, rq) = p.root_pose();
        // Tilt of the pelvis z axis from vertical.
        let zz = 1.0 - 2.0 * (rq[1] * rq[1] + rq[2] * rq[2]);
        r.tilt_max_deg = r.tilt_max_deg.max(zz.clamp(-1.0, 1.0).acos().to_degrees());
        r.box_final = b;
        {
            let q = p.object_state().unwrap().quat;
            let zz = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]);
            r.box_tilt_final_deg = f64::from(zz).clamp(-1.0, 1.0).acos().to_degrees();
        }
        if std::env::var_os("KINO_TRACE").is_some() && p.tick().is_multiple_of(250) {
            eprintln!(
                "t={:5.2} {:?} prog={:.2} hold={} pelvis_z={:.3} box=({:.3},{:.3},{:.3}) hand_err={:.3} com_err={:.3} tilt={:.1} pelvis_x={:.3} ref_z={:.3}",
                p.time(), st.stage, st.progress, st.holding, qpos[2], b.x, b.y, b.z, st.hand_err_m, st.com_err_m, (1.0 - 2.0 * (qpos[4] * qpos[4] + qpos[5] * qpos[5])).clamp(-1.0, 1.0).acos().to_degrees(), qpos[0], wbc.reference()[2]
            );
            let m = p.model();
            let bodyid = m.geom_bodyid();
            let mut names = Vec::new();
            for con in p.data().contact() {
                let bb = [
                    bodyid[con.geom[0] as usize] as usize,
                    bodyid[con.geom[1] as usize] as usize,
                ];
                for (a, c) in [(bb[0], bb[1]), (bb[1], bb[0])] {
                    let n = m
                        .id_to_name(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, a)
                        .unwrap_or("?");
                    if n == "box" {
                        let cn = m
                            .id_to_name(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, c)
                            .unwrap_or("?")
                            .to_string();
                        if !names.contains(&cn) {
                            names.push(cn);
                        }
                    }
                }
            }
            let oq = p.object_state().unwrap().quat;
            // box x axis z-component -> pitch
            let (w, x, y, z) = (oq[0], oq[1], oq[2], oq[3]);
            let xz = 2.0 * (x * z - w * y);
            let yz = 2.0 * (y * z + w * x);
            eprintln!(
                "   box pitch {:.1} roll {:.1} contacts {:?}",
                (-xz).asin().to_degrees(),
                yz.asin().to_degrees(),
                names
            );
        }
    }
    r
}

/// The box 0.50 and 0.52 m ahead of the feet: the range the whole sequence is measured to handle (pick, lift and
/// the return to the floor; 0.47–0.54 m pick and lift, but at 0.47–0.48 and 0.53–0.54 m the robot falls in the
/// place or the release), so the approach must end within 1–2 cm of the stand-off pose.
#[test]
fn the_g1_picks_up_the_box_by_squeezing_it_lifts_it_and_puts_it_down_in_physics() {
    for x in [0.50, 0.52] {
        pick_lift_place(x, false);
    }
}

/// The same with the controller handed over between the lift and the place, as a carry does.
#[test]
fn a_box_handed_over_between_lift_and_place_is_put_down_upright() {
    pick_lift_place(0.51, true);
}

fn pick_lift_place(x: f64, handover: bool) {
    let start = [x, 0.0, BOX_HALF[2]];
    let r = run(start, handover);
    eprintln!("box {x} m ahead: {r:?}");
    assert!(r.held_after_pick, "grasp made after the pick: {r:?}");
    assert!(r.box_lift_max >= 0.10, "box lifted ≥ 0.1 m: {r:?}");
    assert_eq!(
        r.contacts_at_start,
        ipc_schemas::object_contact::ENVIRONMENT,
        "on the floor the box touches only the floor: {r:?}"
    );
    assert!(
        r.held_lift_max >= 0.10,
        "the backend reported the box held (touched by the arms and nothing but the robot) while it was up: {r:?}"
    );
    assert!(
        r.pelvis_min > 0.30 && r.tilt_max_deg < 40.0,
        "never falls: {r:?}"
    );
    let moved = (r.box_final - DVec3::from(start)).truncate().length();
    // Put down as it was picked up: standing on its bottom face, upright, near where it was.
    assert!(
        moved < 0.1 && (r.box_final.z - BOX_HALF[2]).abs() < 0.02 && r.box_tilt_final_deg < 10.0,
        "box back on the floor upright near its start: {r:?}"
    );
    // Each stage starts from the targets the last one ended with: no target and no weight jumps, so the
    // reference does not lurch when a goal arrives (it moved hips and waist 0.3–0.4 rad in 50 ms when stages
    // started from the reference's own task values, which tipped the box out of the hands and, in `kino demo`,
    // the crouched robot over as it stood up).
    assert!(
        r.ref_jump_max < 0.05,
        "reference moves < 0.05 rad in the 50 ms after a goal: {r:?}"
    );
    // A contact-held box moves continuously: no step larger than 2 m/s × dt.
    assert!(r.box_jump_max < 0.004, "no teleport: {r:?}");
}

#[test]
fn the_task_scene_holds_the_box_by_contact_alone_and_refuses_to_move_it_once_physics_runs() {
    let mut p = plant([0.52, 0.0, BOX_HALF[2]]);
    assert_eq!(
        p.equality_constraints(),
        0,
        "no weld or connect constraint in the task scene"
    );
    p.step();
    let again = p.place(&Layout {
        robot_pos: [0.0, 0.0, 0.76],
        robot_yaw: 0.0,
        robot_joints: None,
        object: Some(([2.0, 0.0, BOX_HALF[2]], 0.0)),
    });
    assert!(again.is_err(), "the layout is placed at start-up only");
}

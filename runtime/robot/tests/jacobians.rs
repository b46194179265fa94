//! Frame Jacobians equal central finite differences of FK through the generalised-position integration, for
//! every IK frame, on random configurations; and the integration matches MuJoCo's free-joint convention.
mod common;
use common::{random_qpos, Rng};
use glam::{DMat3, DVec3};
use kino_robot::{rot_log, G1Frames, Model};

#[test]
fn position_and_orientation_jacobians_equal_finite_differences_for_every_ik_frame() {
    let model = Model::g1();
    let fr = G1Frames::new(&model).unwrap();
    let frames = [
        fr.pelvis,
        fr.torso,
        fr.left_foot,
        fr.right_foot,
        fr.left_palm,
        fr.right_palm,
    ];
    let nv = model.nv();
    let mut kin = model.kinematics();
    let mut jp = vec![DVec3::ZERO; nv];
    let mut jr = vec![DVec3::ZERO; nv];
    let mut rng = Rng::seeded(11);
    let h = 1e-6;
    let mut worst = 0.0f64;
    for _ in 0..50 {
        let q0 = random_qpos(&model, &mut rng);
        for &f in &frames {
            model.forward(&q0, &mut kin);
            model.jacobian(&kin, f, &mut jp, &mut jr);
            for c in 0..nv {
                let mut v = vec![0.0; nv];
                v[c] = 1.0;
                let pose = |dt: f64, kin: &mut kino_robot::Kinematics| -> (DVec3, DMat3) {
                    let mut q = q0.clone();
                    model.integrate(&mut q, &v, dt);
                    model.forward(&q, kin);
                    model.frame_pose(kin, f)
                };
                let (pp, rp) = pose(h, &mut kin);
                let (pm, rm) = pose(-h, &mut kin);
                let dp = (pp - pm) / (2.0 * h);
                // World angular velocity: log(R+ R-ᵀ) / 2h.
                let dw = rot_log(rp * rm.transpose()) / (2.0 * h);
                let e = (dp - jp[c]).length().max((dw - jr[c]).length());
                worst = worst.max(e);
                assert!(
                    e <= 1e-6,
                    "frame {f:?} column {c}: jacp {:?} vs fd {dp:?}, jacr {:?} vs fd {dw:?}",
                    jp[c],
                    jr[c]
                );
            }
        }
    }
    eprintln!("worst Jacobian vs finite-difference error {worst:e}");
}

#[test]
fn columns_outside_a_frames_kinematic_chain_are_zero() {
    let model = Model::g1();
    let fr = G1Frames::new(&model).unwrap();
    let mut kin = model.kinematics();
    let q = random_qpos(&model, &mut Rng::seeded(3));
    model.forward(&q, &mut kin);
    let mut jp = vec![DVec3::ONE; model.nv()];
    let mut jr = vec![DVec3::ONE; model.nv()];
    model.jacobian(&kin, fr.left_palm, &mut jp, &mut jr);
    for j in &model.joints {
        let on_chain = model.chain(model.frame_body(fr.left_palm)).contains(&j.dof);
        assert_eq!(
            on_chain,
            j.name.starts_with("left_")
                && !j.name.contains("hip")
                && !j.name.contains("knee")
                && !j.name.contains("ankle")
                || j.name.starts_with("waist"),
            "{}",
            j.name
        );
        if !on_chain {
            assert_eq!(jp[j.dof], DVec3::ZERO, "{}", j.name);
            assert_eq!(jr[j.dof], DVec3::ZERO, "{}", j.name);
        }
    }
}

#[test]
fn integrating_the_root_angular_velocity_rotates_about_the_body_axes_like_mujoco() {
    let model = Model::g1();
    let mut q = model.qpos_zero();
    // Root yawed by 90°: a body-frame x rotation is a world-frame y rotation.
    let s = std::f64::consts::FRAC_1_SQRT_2;
    q[3..7].copy_from_slice(&[s, 0.0, 0.0, s]);
    let mut v = vec![0.0; model.nv()];
    v[3] = 0.3;
    model.integrate(&mut q, &v, 1.0);
    let r = DMat3::from_quat(kino_robot::quat_wxyz([q[3], q[4], q[5], q[6]]));
    let expected =
        DMat3::from_rotation_y(0.3) * DMat3::from_rotation_z(std::f64::consts::FRAC_PI_2);
    assert!(
        (r - expected).abs_diff_eq(DMat3::ZERO, 1e-12),
        "{r:?} vs {expected:?}"
    );
}

use kino_keyframes::{clip, bodies, library};
use kino_robot::G1Frames;
fn main() {
    let p = std::env::args().nth(1).unwrap();
    let c = clip::load(&p, &clip::LoadOptions::default()).unwrap();
    let mut fk = bodies::G1Kinematics::new();
    let fr = G1Frames::new(fk.model()).unwrap();
    let he = [0.2355, 0.2295, 0.204];
    for t in (0..c.frames()).step_by(5) {
        let (rp, rq, q) = (c.root_pos[t], c.root_quat[t], &c.q[t]);
        let lp = fk.frame_position(fr.left_palm, rp, rq, q);
        let rpm = fk.frame_position(fr.right_palm, rp, rq, q);
        let lf = fk.frame_position(fr.left_foot, rp, rq, q);
        let rf = fk.frame_position(fr.right_foot, rp, rq, q);
        let o = c.object.as_ref().map(|o| library::ObjectFrame { pos: o.pos[t], quat: o.quat[t], half_extents: he });
        let (dl, dr, oz) = o.as_ref().map(|o| (library::box_distance(o, lp), library::box_distance(o, rpm), o.pos[2])).unwrap_or((0.0,0.0,0.0));
        println!("{t:3} {:.2}s root ({:.2},{:.2},{:.3}) knee {:.2} soles {:.3} {:.3} palms L{:.3} R{:.3} obj z {:.3}", t as f64/50.0, rp[0], rp[1], rp[2], q[3], lf[2], rf[2], dl, dr, oz);
    }
}

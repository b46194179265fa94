use kino_keyframes::{clip, saliency, bodies};
fn main() {
    let p = std::env::args().nth(1).unwrap();
    let c = clip::load(&p, &clip::LoadOptions::default()).unwrap();
    println!("frames {} fps {} obj {}", c.frames(), c.fps, c.object.is_some());
    let mut fk = bodies::G1Kinematics::new();
    let prm = saliency::SaliencyParams::default();
    let e = saliency::extract_clip(&c, &mut fk, &prm).unwrap();
    println!("cand {:?}", e.candidates);
    for s in &e.leg_scores { println!("  {:3} t={:.2} per {:.2} ph {:.2} ph0 {:.2} share {:.2} g {:.1} rm {}", s.frame, s.frame as f64/c.fps, s.periodicity, s.phase_similarity, s.in_phase_similarity, s.leg_share, e.gamma_filtered[s.frame], s.removed); }
    println!("after leg {:?}", e.after_leg_filter);
    if let Some(o) = &e.object { println!("obj events {:?} t_o {:?}", o.events, o.t_o);
      for ev in &o.events { println!("   ev {} acc {:.2}", ev, o.accel_filtered[*ev]); } }
    println!("retained {:?} new {:?}", e.retained, e.object_new);
    println!("salient {:?}", e.salient);
    println!("salient s {:?}", e.salient.iter().map(|&f| format!("{:.2}", f as f64 / c.fps)).collect::<Vec<_>>());
}

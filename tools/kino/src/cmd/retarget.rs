//! `kino retarget`. The logic lives in `kino_retarget`; this module parses and prints.
use anyhow::{bail, Context};
use kino_retarget::clip::{Clip, KeyframeFile};
use kino_retarget::glam::{DQuat, DVec3};
use kino_retarget::{BoxFrame, Keyframe, Method, RetargetInput, Retargeter};
use kino_robot::spec::parse_floats;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Library keyframe by name (the shipped G1 library, `kino_keyframes`).
    #[arg(long, conflicts_with_all = ["keyframe_file", "clip"])]
    pub keyframe: Option<String>,
    /// A keyframe JSON file (root_pos, root_quat wxyz, q[29], object_pos, object_quat, object_half_extents).
    #[arg(long)]
    pub keyframe_file: Option<PathBuf>,
    /// A motion clip CSV (shared/motions layout) and --frame; default frame: where the object leaves the floor.
    #[arg(long)]
    pub clip: Option<PathBuf>,
    #[arg(long)]
    pub frame: Option<usize>,
    /// Half-extents of the keyframe's own object when its file does not carry them: hx,hy,hz.
    #[arg(long, value_parser = parse_floats::<3>)]
    pub source_half: Option<[f64; 3]>,
    /// The observed object: x,y,z,yaw,hx,hy,hz (yaw: heading in degrees; the keyframe object's tilt is kept).
    #[arg(long, value_parser = parse_floats::<7>)]
    pub object: Option<[f64; 7]>,
    /// Only place the root (object flag false).
    #[arg(long)]
    pub no_object: bool,
    /// Robot's current root: x,y,yaw(deg) (used when only the root is placed without an object).
    #[arg(long, value_parser = parse_floats::<3>)]
    pub current_root: Option<[f64; 3]>,
    #[arg(long, default_value = "qp")]
    pub method: Method,
    /// Draw before/after skeletons next to the boxes (side and top view) into a PNG.
    #[arg(long)]
    pub plot: Option<PathBuf>,
}

/// Default half-extents of the box in the shared box clip (mesh bounding box 0.471 × 0.459 × 0.408 m,
/// shared/motions/README.md).
const LARGEBOX_HALF: [f64; 3] = [0.2355, 0.2295, 0.204];

pub fn run(a: Args, json: bool) -> anyhow::Result<()> {
    let (kf, file_half): (Keyframe, Option<[f64; 3]>) = if let Some(name) = &a.keyframe {
        let lib = kino_keyframes::library::Library::embedded_g1();
        let Some(e) = lib.get(name) else {
            bail!(
                "no keyframe {name:?} in the G1 library (known: {})",
                lib.names().collect::<Vec<_>>().join(", ")
            );
        };
        let quat = |w: [f64; 4]| DQuat::from_xyzw(w[1], w[2], w[3], w[0]).normalize();
        let k = Keyframe {
            root_pos: DVec3::from(e.pose.root_pos),
            root_quat: quat(e.pose.root_quat),
            q: e.pose.q,
            object_pos: e
                .object
                .as_ref()
                .map_or(DVec3::ZERO, |o| DVec3::from(o.pos)),
            object_quat: e.object.as_ref().map_or(DQuat::IDENTITY, |o| quat(o.quat)),
            has_object: e.object.is_some(),
        };
        (k, e.object.as_ref().map(|o| o.half_extents))
    } else if let Some(p) = &a.keyframe_file {
        let text = std::fs::read_to_string(p).with_context(|| p.display().to_string())?;
        let f: KeyframeFile =
            serde_json::from_str(&text).with_context(|| p.display().to_string())?;
        (f.keyframe()?, f.object_half_extents)
    } else if let Some(p) = &a.clip {
        let text = std::fs::read_to_string(p).with_context(|| p.display().to_string())?;
        let clip = Clip::parse(&text).with_context(|| p.display().to_string())?;
        let i = match a.frame {
            Some(i) => i,
            None => clip
                .lift_off_frame(0.005)
                .context("the clip's object never leaves the floor; give --frame")?,
        };
        (clip.frame(i)?, Some(LARGEBOX_HALF))
    } else {
        bail!("give the keyframe: --keyframe NAME, --keyframe-file FILE or --clip CSV [--frame N]");
    };
    let half = a.source_half.or(file_half);
    let source = match (kf.has_object, half) {
        (true, Some(h)) => {
            let q = kf.object_quat;
            Some(BoxFrame::new(
                "source",
                kf.object_pos.to_array(),
                [q.w, q.x, q.y, q.z],
                h,
            )?)
        }
        _ => None,
    };
    let target = match (a.object, &source) {
        (Some(o), Some(s)) => {
            // The target keeps the source's tilt; yaw sets its heading.
            let tilt = kino_retarget::yaw_of(s.rot).inverse() * s.rot;
            let rot = DQuat::from_rotation_z(o[3].to_radians()) * tilt;
            Some(BoxFrame::new(
                "target",
                [o[0], o[1], o[2]],
                [rot.w, rot.x, rot.y, rot.z],
                [o[4], o[5], o[6]],
            )?)
        }
        (Some(o), None) => Some(BoxFrame::new(
            "target",
            [o[0], o[1], o[2]],
            {
                let q = DQuat::from_rotation_z(o[3].to_radians());
                [q.w, q.x, q.y, q.z]
            },
            [o[4], o[5], o[6]],
        )?),
        (None, _) => None,
    };
    let use_object = !a.no_object;
    if use_object && (source.is_none() || target.is_none()) {
        bail!("retargeting to an object needs the keyframe's object (with half-extents) and --object; or pass --no-object");
    }
    let cur = a
        .current_root
        .unwrap_or([kf.root_pos.x, kf.root_pos.y, 0.0]);
    let input = RetargetInput {
        keyframe: kf,
        source_object: source,
        target_object: target,
        current_root_pos: DVec3::new(cur[0], cur[1], kf.root_pos.z),
        current_root_quat: DQuat::from_rotation_z(cur[2].to_radians()),
        use_object,
    };
    let mut r = Retargeter::default();
    r.options.ik.method = a.method;
    let t0 = std::time::Instant::now();
    let out = r.retarget(&input);
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    let out = match out {
        Ok(o) => o,
        Err(e) => {
            if json {
                println!(
                    "{}",
                    serde_json::json!({ "ok": false, "error": e.to_string() })
                );
            }
            bail!("retarget: {e}");
        }
    };
    if let Some(p) = &a.plot {
        kino_retarget::plot::plot_retarget(
            p,
            r.model(),
            &kf,
            source.as_ref(),
            &out.keyframe,
            target.as_ref(),
            "keyframe retargeting",
        )?;
    }
    let file = KeyframeFile::from_keyframe(&out.keyframe, target.map(|t| t.half.to_array()));
    if json {
        println!(
            "{}",
            serde_json::json!({ "ok": true, "time_ms": ms, "keyframe": file, "ik": out.ik })
        );
    } else {
        println!("retargeted in {ms:.2} ms");
        println!(
            "root  pos {:?}  quat(wxyz) {:?}",
            file.root_pos, file.root_quat
        );
        println!(
            "q     {:?}",
            file.q
                .iter()
                .map(|v| (v * 1e4).round() / 1e4)
                .collect::<Vec<_>>()
        );
        if let Some(ik) = &out.ik {
            println!(
                "IK    {:?}: {} iterations ({} QP solves)",
                ik.method, ik.iterations, ik.qp_solves
            );
            for t in &ik.residuals {
                println!("      {:<24} {:.2e}", t.name, t.error);
            }
        }
        if let Some(p) = &a.plot {
            println!("plot  {}", p.display());
        }
    }
    Ok(())
}

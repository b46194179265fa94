//! An executive killed mid-task and started again on its journal continues from the stage it had reached, with
//! fresh goal ids, trusting the journal only where the world agrees.

mod common;

use common::*;
use kino_executive::journal::{Entry, Journal};
use kino_executive::{BuiltinPlanner, Executive, ExecutiveConfig, Resume};
use kino_keyframes::library::Task;

const TARGET: [f64; 4] = [4.0, 1.0, 0.2, 0.0];

fn executive() -> (
    Executive<FakeRealizer>,
    std::rc::Rc<std::cell::RefCell<RealizerLog>>,
) {
    let lib = box_library();
    let builtin = BuiltinPlanner::new(&lib, Task::Box).unwrap();
    let (realizer, rlog, _) = FakeRealizer::new(1);
    let ex = Executive::new(
        ExecutiveConfig::default(),
        lib,
        Box::new(builtin),
        None,
        realizer,
        "Move the box.",
        TARGET,
    );
    (ex, rlog)
}

/// The kinematic world of the builtin walk test: the object follows once lifted, is left at the target after.
fn world_rule(w: &mut World) {
    match w.goals.last().map(|g| g.library_index) {
        Some(2..=4) => {
            w.object.attached = 1;
            w.object.pos = [TARGET[0] as f32, TARGET[1] as f32, 0.2];
        }
        Some(5 | 6) => w.object.attached = 0,
        _ => {}
    }
}

fn names(rlog: &std::rc::Rc<std::cell::RefCell<RealizerLog>>) -> Vec<String> {
    rlog.borrow()
        .retargets
        .iter()
        .map(|c| c.keyframe.clone())
        .collect()
}

#[test]
fn a_restarted_executive_continues_after_the_last_journaled_stage_and_completes_the_task() {
    let dir = std::env::temp_dir().join(format!("kino-exec-journal-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("executive.journal");
    let mut w = World::new();
    w.report(0.02, 0.02, 0.02);
    // The first executive: runs until three stages (approach, pick, lift) are journaled, then is "killed".
    let (mut ex, _) = executive();
    let (mut j, loaded) = Journal::open(&path).unwrap();
    assert_eq!(ex.resume(&loaded.entries), Resume::Fresh);
    j.append(&ex.start_entry()).unwrap();
    let mut stages = 0;
    while stages < 3 && w.t < 30.0 {
        world_rule(&mut w);
        w.step(&mut ex);
        for e in ex.take_journal() {
            stages += usize::from(matches!(e, Entry::Stage { .. }));
            j.append(&e).unwrap();
        }
    }
    assert_eq!(stages, 3);
    let last_id = w.goals.last().unwrap().goal_id;
    drop((ex, j));

    // The second executive, on the same journal.
    let (mut ex, rlog) = executive();
    let (mut j, loaded) = Journal::open(&path).unwrap();
    let r = ex.resume(&loaded.entries);
    assert_eq!(
        r,
        Resume::Resumed {
            stages: 3,
            after: Some("lift_box".into())
        }
    );
    let t_end = w.t + 30.0;
    let mut resumed_agrees = None;
    while !ex.is_done() && w.t < t_end {
        world_rule(&mut w);
        w.step(&mut ex);
        for e in ex.take_journal() {
            if let Entry::Resumed { world_agrees, .. } = &e {
                resumed_agrees = Some(*world_agrees);
            }
            j.append(&e).unwrap();
        }
    }
    let s = ex.summary();
    assert!(s.task_complete && s.success, "{s:?}");
    assert_eq!(s.resumes, 1);
    assert_eq!(resumed_agrees, Some(true), "the box is held, as journaled");
    // The restart asked for the carry first, not for the approach, and its goal ids are new.
    assert_eq!(names(&rlog).first().map(String::as_str), Some("carry_box"));
    let first_new = w.goals.iter().find(|g| g.goal_id > last_id);
    assert!(first_new.is_some());
    // Every stage of the task is in the summary once: three from the journal, the rest after the restart.
    let stage_names: Vec<&str> = s.keyframes.iter().map(|k| k.name.as_str()).collect();
    let expected: Vec<&str> = BOX_STAGES.iter().map(|s| s.0).collect();
    assert_eq!(stage_names, expected);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_journal_the_world_contradicts_makes_its_last_stage_count_as_failed() {
    let (mut ex, rlog) = executive();
    let entries = {
        let (mut first, _) = executive();
        let mut w = World::new();
        w.report(0.02, 0.02, 0.02);
        let mut out = vec![first.start_entry()];
        while out
            .iter()
            .filter(|e| matches!(e, Entry::Stage { .. }))
            .count()
            < 3
            && w.t < 30.0
        {
            world_rule(&mut w);
            w.step(&mut first);
            out.extend(first.take_journal());
        }
        out
    };
    ex.resume(&entries);
    // The box lies on the floor although the journal's lift ended with it held.
    let mut w = World::new();
    w.report(0.02, 0.02, 0.02);
    w.object.attached = 0;
    let mut agrees = None;
    while w.t < 2.0 {
        w.step(&mut ex);
        for e in ex.take_journal() {
            if let Entry::Resumed { world_agrees, .. } = e {
                agrees = Some(world_agrees);
            }
        }
    }
    assert_eq!(agrees, Some(false));
    assert!(ex.take_log().iter().any(|l| l.contains("counts as failed")));
    // The lift is retried (the builtin planner retries a failed stage), not followed by a carry.
    assert_eq!(names(&rlog).first().map(String::as_str), Some("lift_box"));
}

/// The journal of an executive "killed" right after it published the lift (approach and pick finished, the lift
/// begun), and the world at that moment.
fn killed_during_the_lift() -> (Vec<Entry>, World) {
    let (mut first, _) = executive();
    let mut w = World::new();
    w.report(0.02, 0.02, 0.02);
    let mut out = vec![first.start_entry()];
    let lift_begun = |out: &[Entry]| {
        out.iter()
            .any(|e| matches!(e, Entry::Begin { record, .. } if record.name == "lift_box"))
    };
    while !lift_begun(&out) && w.t < 30.0 {
        world_rule(&mut w);
        w.step(&mut first);
        out.extend(first.take_journal());
    }
    assert!(lift_begun(&out), "the lift was never begun");
    (out, w)
}

#[test]
fn a_stage_under_way_at_the_kill_is_followed_to_its_end_not_decided_again() {
    let (entries, mut w) = killed_during_the_lift();
    let lift_id = w.goals.last().unwrap().goal_id;
    assert_eq!(w.status.goal_id, lift_id, "control follows the lift");
    let (mut ex, rlog) = executive();
    assert_eq!(
        ex.resume(&entries),
        Resume::Resumed {
            stages: 2,
            after: Some("crouch_to_pick_box".into())
        }
    );
    // The box is off the floor in the hands, as the lift has taken it: the journal's last finished stage (the pick,
    // object not held) disagrees with the world, and that is no failure of the pick.
    let mut adopted = None;
    let mut log = Vec::new();
    let t_end = w.t + 30.0;
    while !ex.is_done() && w.t < t_end {
        world_rule(&mut w);
        w.step(&mut ex);
        for e in ex.take_journal() {
            if let Entry::Resumed { adopted: a, .. } = &e {
                adopted = Some(a.clone());
            }
        }
        log.extend(ex.take_log());
    }
    assert_eq!(adopted, Some(Some("lift_box".to_string())), "{log:#?}");
    assert!(
        !log.iter().any(|l| l.contains("counts as failed")),
        "{log:#?}"
    );
    let s = ex.summary();
    assert!(s.task_complete && s.success, "{s:?}");
    // Nothing was asked again: the restart's first request is the carry, after the adopted lift ended.
    assert_eq!(names(&rlog).first().map(String::as_str), Some("carry_box"));
    let stage_names: Vec<&str> = s.keyframes.iter().map(|k| k.name.as_str()).collect();
    let expected: Vec<&str> = BOX_STAGES.iter().map(|s| s.0).collect();
    assert_eq!(stage_names, expected);
}

#[test]
fn a_stage_begun_whose_goal_never_reached_control_is_decided_again() {
    let (entries, mut w) = killed_during_the_lift();
    // Killed between the journal and the publish: control still follows the pick's goal.
    let lift = w.goals.pop().unwrap();
    w.status.goal_id = w.goals.last().unwrap().goal_id;
    assert_ne!(w.status.goal_id, lift.goal_id);
    let (mut ex, rlog) = executive();
    ex.resume(&entries);
    let mut log = Vec::new();
    let mut agrees = None;
    while w.t < 40.0 && names(&rlog).is_empty() {
        w.step(&mut ex);
        for e in ex.take_journal() {
            if let Entry::Resumed {
                world_agrees,
                adopted,
                ..
            } = e
            {
                assert_eq!(adopted, None);
                agrees = Some(world_agrees);
            }
        }
        log.extend(ex.take_log());
    }
    assert!(log.iter().any(|l| l.contains("decided again")), "{log:#?}");
    // The box still lies as the pick left it: the pick stands, and the lift is asked for again.
    assert_eq!(agrees, Some(true));
    assert_eq!(names(&rlog).first().map(String::as_str), Some("lift_box"));
    assert!(w.goals.last().unwrap().goal_id > lift.goal_id);
}

#[test]
fn another_tasks_journal_is_not_resumed() {
    let (mut ex, _) = executive();
    let other = [Entry::Start {
        instruction: "Something else.".into(),
        target: [0.0, 0.0],
    }];
    assert_eq!(ex.resume(&other), Resume::Fresh);
}

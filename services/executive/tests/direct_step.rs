//! The direct-step rule: a short move whose curvature-bounded path loops is stepped to directly.

use kino_executive::executive::direct_step;

fn deg(d: f32) -> f32 {
    d.to_radians()
}

/// The carry of an eval trial (box at (1.57, −0.83), target (1.56, −1.72)): the path planner's goals from the
/// robot holding the box to its carry pose 0.51 m away, a loop through 324°.
fn recorded_loop() -> ([f32; 3], [f32; 3], Vec<[f32; 3]>) {
    let start = [1.01, -0.85, deg(0.0)];
    let end = [1.27, -1.29, deg(-57.0)];
    let path = [
        (1.21, -0.74, 47.0),
        (1.31, -0.51, 91.0),
        (1.20, -0.28, 136.0),
        (0.97, -0.18, -179.0),
        (0.73, -0.28, -134.0),
        (0.64, -0.52, -90.0),
        (0.74, -0.75, -45.0),
        (1.27, -1.29, -57.0),
    ]
    .map(|(x, y, a)| [x, y, deg(a)])
    .to_vec();
    (start, end, path)
}

#[test]
fn a_short_move_whose_planned_path_loops_is_stepped_to_directly_and_says_why() {
    let (start, end, path) = recorded_loop();
    let why = direct_step(start, end, &path).expect("a loop for a 0.51 m move is replaced");
    assert!(why.contains("turns 32"), "{why}");
    assert!(why.contains("0.51 m"), "{why}");
    assert!(why.contains("needing 57°"), "{why}");
}

#[test]
fn a_path_that_turns_only_as_much_as_the_move_needs_is_kept() {
    // A half turn to a pose 0.8 m behind: the path must turn 180°, and it does no more.
    let start = [0.0, 0.0, 0.0];
    let end = [-0.8, 0.0, deg(180.0)];
    let path: Vec<[f32; 3]> = [
        (0.2, 0.2, 45.0),
        (0.2, 0.5, 90.0),
        (0.0, 0.66, 135.0),
        (-0.2, 0.5, 180.0),
    ]
    .map(|(x, y, a)| [x, y, deg(a)])
    .into_iter()
    .chain([end])
    .collect();
    assert_eq!(direct_step(start, end, &path), None);
}

#[test]
fn a_long_move_keeps_its_planned_path_even_when_it_loops() {
    let (start, _, path) = recorded_loop();
    let far = [start[0] + 1.2, start[1], deg(-57.0)];
    let mut path = path;
    *path.last_mut().unwrap() = far;
    assert_eq!(direct_step(start, far, &path), None);
}

#[test]
fn a_single_goal_or_a_non_finite_pose_is_left_to_the_planner() {
    let (start, end, _) = recorded_loop();
    assert_eq!(direct_step(start, end, &[end]), None);
    let nan = [f32::NAN, 0.0, 0.0];
    assert_eq!(direct_step(start, nan, &[nan, nan]), None);
}

//! A NaN, an out-of-range or a stale sample never reaches the filter state: it is refused, counted, the estimate's
//! valid flag drops (and with it the robot state's ESTIMATED flag), and the estimator then continues exactly as if
//! the sample had never come.

mod common;
use ipc_schemas::{state_flags, RobotState};
use kino_estimator::{Estimator, EstimatorConfig, Rejection, Sample};

fn warm() -> Estimator {
    let mut est = Estimator::g1(EstimatorConfig::default()).unwrap();
    for k in 0..500 {
        est.update(&common::sample(k)).unwrap();
    }
    est
}

#[test]
fn a_refused_sample_changes_nothing_but_the_valid_flag_and_the_counters() {
    type Spoil = fn(&mut Sample);
    let cases: [(&str, Spoil, Rejection); 6] = [
        ("NaN gyro", |s| s.gyro[2] = f64::NAN, Rejection::NonFinite),
        (
            "infinite joint angle",
            |s| s.q[7] = f64::INFINITY,
            Rejection::NonFinite,
        ),
        (
            "zero quaternion",
            |s| s.imu_quat = [0.0; 4],
            Rejection::Implausible,
        ),
        (
            "saturated accelerometer",
            |s| s.accel = [0.0, 0.0, 400.0],
            Rejection::Implausible,
        ),
        (
            "repeated (stale) sample",
            |s| s.time_s = common::sample(499).time_s,
            Rejection::Stale,
        ),
        (
            "older sample",
            |s| s.time_s = common::sample(495).time_s,
            Rejection::Stale,
        ),
    ];
    for (what, spoil, why) in cases {
        let mut est = warm();
        let mut twin = warm();
        let before = *est.estimate();
        let cov = *est.covariance();
        let mut bad = common::sample(500);
        spoil(&mut bad);
        assert_eq!(est.update(&bad).unwrap_err(), why, "{what}");
        let after = *est.estimate();
        assert!(!after.valid, "{what}: the estimate is flagged invalid");
        assert_eq!(
            kino_estimator::Estimate {
                valid: true,
                ..after
            },
            before,
            "{what}: the estimate's fields are the last good ones"
        );
        assert_eq!(*est.covariance(), cov, "{what}: covariance untouched");
        let mut s = RobotState {
            flags: state_flags::ESTIMATED,
            ..RobotState::default()
        };
        after.write_to(&mut s);
        assert_eq!(s.flags & state_flags::ESTIMATED, 0, "{what}: flag dropped");
        // Afterwards: the same as an estimator that never saw it.
        for k in 500..700 {
            let a = *est.update(&common::sample(k)).unwrap();
            let b = *twin.update(&common::sample(k)).unwrap();
            assert_eq!(a, b, "{what}: sample {k}");
        }
        assert!(est.estimate().valid);
        let c = est.counters();
        assert_eq!(c.non_finite + c.implausible + c.stale, 1, "{what}: {c:?}");
        let mut s = RobotState::default();
        est.estimate().write_to(&mut s);
        assert_eq!(s.flags & state_flags::ESTIMATED, state_flags::ESTIMATED);
    }
}

#[test]
fn nothing_is_estimated_before_the_first_good_sample() {
    let mut est = Estimator::g1(EstimatorConfig::default()).unwrap();
    assert!(!est.estimate().valid);
    let mut s = common::sample(0);
    s.accel[1] = f64::NAN;
    assert!(est.update(&s).is_err());
    assert!(!est.estimate().valid);
    assert!(est.update(&common::sample(1)).unwrap().valid);
}

//! The estimator allocates nothing per update: 20000 updates (accepted, rejected, with contact changing and a
//! gap) with the counting allocator armed.

#[global_allocator]
static ALLOC: kino_rt::CountingAlloc = kino_rt::CountingAlloc;

mod common;
use kino_estimator::{Estimator, EstimatorConfig};

#[test]
fn twenty_thousand_updates_allocate_nothing() {
    let mut est = Estimator::g1(EstimatorConfig::default()).unwrap();
    let mut contacts_seen = [false; 2];
    let (mut ok, mut refused) = (0, 0);
    kino_rt::alloc::arm();
    let before = kino_rt::alloc::armed_allocations();
    let mut gap_s = 0.0;
    for k in 0..20_000usize {
        let mut s = common::sample(k);
        match k % 1000 {
            // A NaN, a stale repeat, a gap of 50 ms (the clock jumps ahead and stays ahead).
            100 => s.accel[0] = f64::NAN,
            200 => s.time_s = common::sample(k - 1).time_s + gap_s,
            300 => gap_s += 0.05,
            _ => {}
        }
        if k % 1000 != 200 {
            s.time_s += gap_s;
        }
        match est.update(&s) {
            Ok(e) => {
                ok += 1;
                contacts_seen[0] |= !e.foot_contact[0];
                contacts_seen[1] |= e.foot_contact[0] && e.foot_contact[1];
            }
            Err(_) => refused += 1,
        }
    }
    let allocations = kino_rt::alloc::armed_allocations() - before;
    kino_rt::alloc::disarm();
    assert_eq!(allocations, 0, "allocations in 20000 updates");
    assert_eq!(refused, 40, "20 NaN and 20 stale samples refused");
    assert_eq!(ok, 20_000 - 40);
    assert_eq!(
        contacts_seen,
        [true, true],
        "single and double support both occurred"
    );
    assert!(est.counters().gaps >= 20);
}

//! The Q-learning view on hand-made data with hand-computed answers:
//! which rows become transitions, masks, trajectory ends and returns,
//! action clipping, each reward shaping, Minari-style stored next states,
//! and the task check.

use dac::data::{NextObsSource, RawDataset, RewardShaping, Transitions, ViewOptions, check_task};
use dac::task::Task;

/// 1-D observations equal to the row index; rows 2 (terminal) and 5
/// (timeout) end episodes; row 7 is the last. Actions: column 0 is
/// -1.0005, -1, then -0.5; column 1 is 1.
fn raw() -> RawDataset {
    RawDataset {
        obs_dim: 1,
        act_dim: 2,
        len: 8,
        observations: (0..8).map(|i| i as f32).collect(),
        // Row 0 lies just beyond -1 (within the 1e-3 tolerance: clipped).
        actions: (0..8)
            .flat_map(|i| [[-1.0005, -1.0, -0.5][i.min(2)], 1.0])
            .collect(),
        rewards: vec![1., 2., 3., 4., 5., 6., 7., 8.],
        terminals: vec![false, false, true, false, false, false, false, false],
        timeouts: vec![false, false, false, false, false, true, false, false],
        ..Default::default()
    }
}

fn view(raw: &RawDataset, shaping: RewardShaping) -> Transitions {
    Transitions::from_raw(
        raw,
        &ViewOptions {
            shaping,
            clip_actions: true,
        },
    )
    .unwrap()
}

#[test]
fn rows_masks_ends_and_returns() {
    let t = view(&raw(), RewardShaping::None);
    // Row 5 (timeout) and row 7 (last) are dropped.
    assert_eq!(t.rows, vec![0, 1, 2, 3, 4, 6]);
    assert_eq!(t.obs, vec![0., 1., 2., 3., 4., 6.]);
    assert_eq!(t.next_obs, vec![1., 2., 3., 4., 5., 7.]);
    assert_eq!(t.masks, vec![1., 1., 0., 1., 1., 1.]);
    // Ends: the terminal (k=2), the gap left by the timeout (next 5 vs obs 6), the last.
    assert_eq!(
        t.trajectory_ends,
        vec![false, false, true, false, true, true]
    );
    assert_eq!(t.trajectory_returns, vec![6.0, 9.0, 7.0]);
    assert_eq!(t.rewards, vec![1., 2., 3., 4., 5., 7.]);
    // Actions clipped to 1 - 1e-5 on both sides.
    let lim = 1.0 - 1e-5;
    assert_eq!(t.actions[0], -lim); // -1.0005
    assert_eq!(t.actions[1], lim); // 1.0
    assert_eq!(t.actions[2], -lim); // -1.0
    assert_eq!(t.actions[4], -0.5);
    let unclipped = Transitions::from_raw(
        &raw(),
        &ViewOptions {
            shaping: RewardShaping::None,
            clip_actions: false,
        },
    )
    .unwrap();
    assert_eq!(unclipped.actions[0], -1.0005);
}

#[test]
fn every_shaping_rule() {
    let r = |s| view(&raw(), s).rewards;
    // Returns 6, 9, 7: iql scale = 1000 / (9 - 6).
    let scale = (1000.0f64 / 3.0) as f32;
    assert_eq!(
        r(RewardShaping::IqlLocomotion),
        vec![
            scale,
            2. * scale,
            3. * scale,
            4. * scale,
            5. * scale,
            7. * scale
        ]
    );
    assert_eq!(
        r(RewardShaping::AntmazeMinusOne),
        vec![0., 1., 2., 3., 4., 6.]
    );
    assert_eq!(
        r(RewardShaping::AntmazeScaled),
        vec![2., 6., 10., 14., 18., 26.]
    );
    assert_eq!(
        r(RewardShaping::AntmazeMinusQuarter),
        vec![1.5, 3.5, 5.5, 7.5, 9.5, 13.5]
    );
    assert_eq!(
        r(RewardShaping::AntmazeX100),
        vec![100., 200., 300., 400., 500., 700.]
    );
    assert_eq!(
        view(&raw(), RewardShaping::AntmazeX100).trajectory_returns,
        vec![6.0, 9.0, 7.0],
        "returns stay raw"
    );
}

#[test]
fn iql_needs_different_returns() {
    let mut one = raw();
    one.terminals = vec![false; 8];
    one.timeouts = vec![false; 8];
    let err = Transitions::from_raw(&one, &ViewOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("iql_locomotion") && err.contains("all 1 have return 28"),
        "{err}"
    );
}

#[test]
fn stored_next_observations_keep_the_last_row() {
    let mut m = raw();
    m.next_observations = Some((0..8).map(|i| 100.0 + i as f32).collect());
    m.next_obs_source = NextObsSource::Stored;
    let t = view(&m, RewardShaping::None);
    assert_eq!(t.rows, vec![0, 1, 2, 3, 4, 6, 7]);
    assert_eq!(t.next_obs, vec![100., 101., 102., 103., 104., 106., 107.]);
    // Every stored s' differs from the next s: each transition ends a trajectory.
    assert!(t.trajectory_ends.iter().all(|&e| e));
    // The default (D4RL) source ignores a stored next_observations.
    m.next_obs_source = NextObsSource::FollowingRow;
    assert_eq!(
        view(&m, RewardShaping::None).next_obs,
        vec![1., 2., 3., 4., 5., 7.]
    );
}

#[test]
fn nothing_left_is_an_error() {
    let mut d = raw();
    d.timeouts = vec![true; 8];
    let err = Transitions::from_raw(&d, &ViewOptions::default())
        .unwrap_err()
        .to_string();
    assert!(err.contains("view is empty: none of the 8 rows"), "{err}");
}

#[test]
fn task_check_and_names() {
    let t = view(&raw(), RewardShaping::None);
    let err = check_task(&t, Task::Hopper).unwrap_err().to_string();
    assert!(
        err.contains("size 1") && err.contains("size 2") && err.contains("hopper needs 11 and 3"),
        "{err}"
    );
    let mut bandit = raw();
    bandit.act_dim = 2;
    check_task(&view(&bandit, RewardShaping::None), Task::Bandit).unwrap();

    for s in RewardShaping::ALL {
        assert_eq!(s.name().parse::<RewardShaping>().unwrap(), s);
        assert_eq!(
            serde_json::to_string(&s).unwrap(),
            format!("\"{}\"", s.name())
        );
    }
    assert_eq!(RewardShaping::default(), RewardShaping::IqlLocomotion);
    // The authors' antmaze runs used the trajectory-return rule too.
    assert_eq!(
        RewardShaping::default_for(Task::Antmaze),
        RewardShaping::IqlLocomotion
    );
    assert!("antmaze".parse::<RewardShaping>().is_err());
}

#[test]
fn actions_far_outside_the_unit_box_are_an_error() {
    let mut d = raw();
    d.actions[3 * 2 + 1] = 1.002; // row 3, column 1
    for clip_actions in [true, false] {
        let err = Transitions::from_raw(
            &d,
            &ViewOptions {
                shaping: RewardShaping::None,
                clip_actions,
            },
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("key 'actions': row 3 column 1 is 1.002")
                && err.contains("more than 1e-3 outside [-1, 1]"),
            "{err}"
        );
    }
    // Even a dropped row (5 is a timeout) must be representable.
    let mut d = raw();
    d.actions[5 * 2] = -7.0;
    let err = Transitions::from_raw(&d, &ViewOptions::default()).unwrap_err();
    assert!(err.to_string().contains("row 5 column 0 is -7"), "{err}");
    // Just inside the tolerance: accepted and clipped.
    let mut d = raw();
    d.actions[3 * 2 + 1] = 1.0009;
    let t = view(&d, RewardShaping::None);
    assert_eq!(t.actions[3 * 2 + 1], 1.0 - 1e-5);
}

#[test]
fn a_single_row_leaves_an_empty_view() {
    let d = RawDataset {
        obs_dim: 1,
        act_dim: 1,
        len: 1,
        observations: vec![0.0],
        actions: vec![0.0],
        rewards: vec![1.0],
        terminals: vec![true],
        timeouts: vec![false],
        ..Default::default()
    };
    let err = Transitions::from_raw(&d, &ViewOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("the Q-learning view is empty") && err.contains("none of the 1 rows"),
        "{err}"
    );
}

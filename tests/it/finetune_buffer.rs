//! The fine-tuning ring buffer (`dac::data::ring`): the initial fill (all
//! transitions, or a seeded uniform subset), insertion order and
//! wrap-around, batches of distinct rows drawn uniformly, the online mask
//! rule, and online rewards shaped with the offline data's scale.

use dac::data::{
    Batch, RawDataset, RewardShaping, RingBuffer, Transitions, ViewOptions, online_mask,
};
use dac::tensor::Rng;

/// A view of `n` one-step-apart transitions with s = [k, k + 0.5], a = k / n
/// and reward k, in episodes of 10 steps ending by timeout.
fn view(n: usize, shaping: RewardShaping) -> Transitions {
    let rows = n + n / 10 + 1;
    let raw = RawDataset {
        obs_dim: 2,
        act_dim: 1,
        len: rows,
        observations: (0..rows).flat_map(|k| [k as f32, k as f32 + 0.5]).collect(),
        actions: (0..rows).map(|k| k as f32 / rows as f32).collect(),
        rewards: (0..rows).map(|k| k as f32).collect(),
        terminals: vec![false; rows],
        timeouts: (0..rows).map(|k| k % 11 == 10).collect(),
        ..Default::default()
    };
    Transitions::from_raw(
        &raw,
        &ViewOptions {
            shaping,
            clip_actions: true,
        },
    )
    .unwrap()
}

#[test]
fn all_offline_rows_in_order_when_they_fit() {
    let v = view(50, RewardShaping::None);
    let b = RingBuffer::from_offline(&v, 80, 1).unwrap();
    assert_eq!((b.len, b.insert, b.capacity), (v.len, v.len, 80));
    for k in 0..v.len {
        let (s, a, r, s2, m) = b.row(k);
        assert_eq!(s, &v.obs[2 * k..2 * k + 2]);
        assert_eq!(a, &v.actions[k..k + 1]);
        assert_eq!((r, m), (v.rewards[k], v.masks[k]));
        assert_eq!(s2, &v.next_obs[2 * k..2 * k + 2]);
    }
}

#[test]
fn a_seeded_uniform_subset_when_they_do_not() {
    let v = view(200, RewardShaping::None);
    let b = RingBuffer::from_offline(&v, 64, 7).unwrap();
    assert_eq!(
        (b.len, b.insert),
        (64, 0),
        "full: the next row overwrites slot 0"
    );
    // The first 64 of the seeded permutation, in that order.
    let mut perm: Vec<usize> = (0..v.len).collect();
    Rng::new(7).shuffle(&mut perm);
    for (slot, &k) in perm[..64].iter().enumerate() {
        assert_eq!(b.row(slot).2, v.rewards[k], "slot {slot}");
    }
    assert_eq!(b, RingBuffer::from_offline(&v, 64, 7).unwrap());
    assert_ne!(b, RingBuffer::from_offline(&v, 64, 8).unwrap());
    assert!(RingBuffer::from_offline(&v, 0, 7).is_err());
}

#[test]
fn online_rows_go_in_order_and_wrap_over_the_oldest() {
    let v = view(20, RewardShaping::None);
    let n = v.len;
    let mut b = RingBuffer::from_offline(&v, n + 3, 1).unwrap();
    let push = |b: &mut RingBuffer, x: f32| b.push(&[x, x], &[0.5], x, &[x + 1.0, x], 1.0);
    for x in [100.0, 101.0, 102.0] {
        push(&mut b, x);
    }
    assert_eq!((b.len, b.insert), (n + 3, 0));
    assert_eq!(
        (b.row(n).2, b.row(n + 1).2, b.row(n + 2).2),
        (100.0, 101.0, 102.0)
    );
    // Full: the next two overwrite the first two offline rows.
    push(&mut b, 103.0);
    push(&mut b, 104.0);
    assert_eq!((b.len, b.insert), (n + 3, 2));
    assert_eq!((b.row(0).2, b.row(1).2), (103.0, 104.0));
    assert_eq!(
        b.row(2).2,
        v.rewards[2],
        "the third offline row is still there"
    );
}

#[test]
fn batches_are_distinct_uniform_and_include_online_rows() {
    let v = view(300, RewardShaping::None);
    let mut b = RingBuffer::from_offline(&v, 400, 1).unwrap();
    for k in 0..100 {
        let x = 1000.0 + k as f32;
        b.push(&[x, x], &[0.0], x, &[x, x], 1.0);
    }
    assert_eq!(b.len, 400);
    let mut rng = Rng::new(3);
    let mut out = Batch::zeros(0, 2, 1);
    let mut counts = vec![0usize; b.len];
    let (draws, n) = (4000, 64);
    let mut online_seen = 0;
    for _ in 0..draws {
        let rows = b.sample(n, &mut rng, &mut out);
        let mut seen = vec![false; b.len];
        for (i, &k) in rows.iter().enumerate() {
            assert!(!seen[k], "row {k} twice in one batch");
            seen[k] = true;
            counts[k] += 1;
            assert_eq!(
                out.r.get(i, 0),
                b.row(k).2,
                "the batch holds the rows drawn"
            );
        }
        online_seen += rows.iter().filter(|&&k| k >= 300).count();
    }
    // Each row with probability 64/400 per draw: 640 expected, sd 23.
    let expect = (draws * n) as f64 / b.len as f64;
    assert!(
        counts
            .iter()
            .all(|&c| (c as f64 - expect).abs() < 6.0 * 23.2),
        "counts {:?}..{:?}",
        counts.iter().min(),
        counts.iter().max()
    );
    // A quarter of the rows are online: about a quarter of every batch.
    let share = online_seen as f64 / (draws * n) as f64;
    assert!((share - 0.25).abs() < 0.01, "online share {share}");
}

#[test]
fn mask_is_zero_only_for_a_true_termination() {
    assert_eq!(online_mask(true, false), 0.0, "termination");
    assert_eq!(
        online_mask(false, true),
        1.0,
        "truncation by the time limit"
    );
    assert_eq!(
        online_mask(true, true),
        1.0,
        "termination on the last allowed step"
    );
    assert_eq!(online_mask(false, false), 1.0, "the episode goes on");
}

#[test]
fn online_rewards_are_shaped_with_the_offline_scale() {
    // Trajectory returns: episodes of 10 rewards k..k+9 (timeouts every 11
    // rows; the timeout row is dropped from the view but counts in its
    // return).
    let v = view(100, RewardShaping::IqlLocomotion);
    let returns = &v.trajectory_returns;
    let (lo, hi) = (
        returns.iter().copied().fold(f64::INFINITY, f64::min),
        returns.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    );
    let m = RewardShaping::IqlLocomotion.map(returns).unwrap();
    let want_scale = (1000.0 / (hi - lo)) as f32;
    assert_eq!(m.scale, want_scale);
    for raw in [0.0f32, 1.0, 3.5, -2.0] {
        assert_eq!(m.apply(raw), raw * want_scale);
    }
    // The same map the offline rewards got: raw reward k became k * scale.
    let raw = view(100, RewardShaping::None);
    for k in 0..v.len {
        assert_eq!(v.rewards[k], m.apply(raw.rewards[k]));
    }
    // The antmaze rules are fixed maps.
    let am = RewardShaping::AntmazeMinusOne.map(&[]).unwrap();
    assert_eq!((am.apply(1.0), am.apply(0.0)), (0.0, -1.0));
    let sc = RewardShaping::AntmazeScaled.map(&[]).unwrap();
    assert_eq!(sc.apply(1.0), 2.0);
}

#[test]
fn online_rows_put_back_into_a_rebuilt_buffer_give_the_same_buffer() {
    // Offline 30 rows in a ring of 40; 0, 7, 40 and 95 online pushes (no
    // wrap, filling up, one wrap, several wraps).
    let v = view(30, RewardShaping::None);
    for pushes in [0usize, 7, 40, 95] {
        let mut b = RingBuffer::from_offline(&v, 40, 3).unwrap();
        for k in 0..pushes {
            let x = 1000.0 + k as f32;
            b.push(
                &[x, -x],
                &[0.5],
                x,
                &[x + 1.0, 0.0],
                (k % 3 != 0) as u8 as f32,
            );
        }
        let rows = b.online_rows();
        assert_eq!(rows.pushed, pushes as u64);
        assert_eq!(rows.rewards.len(), pushes.min(40));
        // Oldest first: the newest min(pushes, C) pushes in push order.
        let first = pushes - pushes.min(40);
        for (j, &r) in rows.rewards.iter().enumerate() {
            assert_eq!(r, 1000.0 + (first + j) as f32);
        }
        let mut rebuilt = RingBuffer::from_offline(&v, 40, 3).unwrap();
        rebuilt.restore_online(&rows).unwrap();
        assert_eq!(rebuilt, b, "{pushes} pushes");
        // Both go on identically.
        let (mut r1, mut r2) = (Rng::new(5), Rng::new(5));
        let (mut o1, mut o2) = (Batch::zeros(0, 2, 1), Batch::zeros(0, 2, 1));
        assert_eq!(
            b.sample(16, &mut r1, &mut o1),
            rebuilt.sample(16, &mut r2, &mut o2)
        );
        assert_eq!(o1, o2);
        // A restore into a buffer of another shape is refused.
        let mut other = RingBuffer::from_offline(&view(30, RewardShaping::None), 20, 3).unwrap();
        if pushes > 20 {
            assert!(other.restore_online(&rows).is_err());
        }
    }
}

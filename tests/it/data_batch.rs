//! The batcher: shuffled passes visit each transition once per pass, every
//! batch is full, runs are deterministic per seed, and a state saved with
//! serde resumes bit-exactly, in both sampling modes.

use dac::data::{Batch, Batcher, RawDataset, RewardShaping, Sampling, Transitions, ViewOptions};

fn draw(b: &mut Batcher, batches: usize, size: usize) -> Vec<usize> {
    (0..batches)
        .flat_map(|_| b.next_indices(size).to_vec())
        .collect()
}

#[test]
fn shuffled_passes_cover_every_index_once() {
    let len = 23;
    let mut b = Batcher::new(len, Sampling::Shuffled, 1).unwrap();
    // 7 batches of 10 = 70 indices = 3 full passes + 1.
    let idx = draw(&mut b, 7, 10);
    assert_eq!(idx.len(), 70);
    for pass in idx.chunks(len).take(3) {
        let mut p = pass.to_vec();
        p.sort();
        assert_eq!(p, (0..len).collect::<Vec<_>>(), "a pass is a permutation");
    }
    assert_eq!(b.passes(), 4);
    assert_ne!(idx[..len], idx[len..2 * len], "passes are reshuffled");
    assert_ne!(
        idx[..len].to_vec(),
        (0..len).collect::<Vec<_>>(),
        "shuffled at all"
    );
}

#[test]
fn same_seed_same_batches_other_seed_other_batches() {
    let a = draw(
        &mut Batcher::new(100, Sampling::Shuffled, 9).unwrap(),
        5,
        32,
    );
    let b = draw(
        &mut Batcher::new(100, Sampling::Shuffled, 9).unwrap(),
        5,
        32,
    );
    let c = draw(
        &mut Batcher::new(100, Sampling::Shuffled, 10).unwrap(),
        5,
        32,
    );
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn resume_is_bit_exact() {
    for sampling in [Sampling::Shuffled, Sampling::WithReplacement] {
        let mut whole = Batcher::new(50, sampling, 4).unwrap();
        let expected = draw(&mut whole, 12, 16);

        let mut first = Batcher::new(50, sampling, 4).unwrap();
        let mut got = draw(&mut first, 5, 16); // stops mid-pass (80 = 50 + 30)
        let saved = serde_json::to_string(&first).unwrap();
        drop(first);
        let mut resumed: Batcher = serde_json::from_str(&saved).unwrap();
        got.extend(draw(&mut resumed, 7, 16));
        assert_eq!(got, expected, "{sampling:?}");
        assert_eq!(resumed, whole);
    }
}

#[test]
fn with_replacement_is_uniform_and_in_range() {
    let len = 10;
    let mut b = Batcher::new(len, Sampling::WithReplacement, 2).unwrap();
    let idx = draw(&mut b, 100, 100);
    let mut counts = vec![0usize; len];
    for &i in &idx {
        counts[i] += 1;
    }
    // 10,000 draws: each count is 1000 +- about 30 (one sd).
    assert!(
        counts.iter().all(|&c| (850..1150).contains(&c)),
        "{counts:?}"
    );
}

#[test]
fn gather_copies_the_chosen_rows() {
    let raw = RawDataset {
        obs_dim: 2,
        act_dim: 1,
        len: 4,
        observations: vec![0., 1., 10., 11., 20., 21., 30., 31.],
        actions: vec![0.1, 0.2, 0.3, 0.4],
        rewards: vec![1., 2., 3., 4.],
        terminals: vec![false, true, false, false],
        timeouts: vec![false; 4],
        ..Default::default()
    };
    let t = Transitions::from_raw(
        &raw,
        &ViewOptions {
            shaping: RewardShaping::None,
            clip_actions: true,
        },
    )
    .unwrap();
    let mut batch = Batch::zeros(5, 2, 1);
    t.gather(&[2, 0, 1], &mut batch);
    assert_eq!(batch.len(), 3);
    assert_eq!(batch.s.to_row_major(), vec![20., 21., 0., 1., 10., 11.]);
    assert_eq!(batch.s2.to_row_major(), vec![30., 31., 10., 11., 20., 21.]);
    assert_eq!(batch.a.to_row_major(), vec![0.3, 0.1, 0.2]);
    assert_eq!(batch.r.to_row_major(), vec![3., 1., 2.]);
    assert_eq!(batch.mask.to_row_major(), vec![1., 1., 0.]);
    t.gather(&[1], &mut batch);
    assert_eq!(batch.len(), 1);
    assert_eq!(
        batch.s.to_row_major(),
        vec![10., 11.],
        "rows follow the indices"
    );
}

#[test]
fn empty_dataset_is_an_error_not_a_panic() {
    for sampling in [Sampling::Shuffled, Sampling::WithReplacement] {
        let err = Batcher::new(0, sampling, 1).unwrap_err().to_string();
        assert!(err.contains("empty dataset"), "{err}");
    }
    assert_eq!(Batcher::new(1, Sampling::Shuffled, 1).unwrap().len(), 1);
}

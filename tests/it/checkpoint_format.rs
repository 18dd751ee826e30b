//! Checkpoints of the current format (format 1) still load: a tiny run's
//! checkpoint written by `dac` before the shared codec (`dac::codec`)
//! existed is kept in tests/fixtures/checkpoint-format1. It loads, its
//! tensors have the shapes of its settings, and saving the loaded state
//! again writes the same tensor file byte for byte. Other format numbers
//! are refused with a message naming both.

use std::path::PathBuf;

use dac::dac::Agent;
use dac::nn::ParamSet;
use dac::train::checkpoint::{load, load_latest, save};

fn fixture() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/checkpoint-format1")
}

fn copy_to(name: &str) -> PathBuf {
    let dst = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("checkpoint_format")
        .join(name);
    let _ = std::fs::remove_dir_all(&dst);
    std::fs::create_dir_all(dst.join("checkpoints")).unwrap();
    for f in [
        "step-0000000020.json",
        "step-0000000020.safetensors",
        "latest",
    ] {
        std::fs::copy(
            fixture().join("checkpoints").join(f),
            dst.join("checkpoints").join(f),
        )
        .unwrap();
    }
    dst
}

#[test]
fn format_1_checkpoint_loads_and_round_trips_byte_for_byte() {
    let run = copy_to("roundtrip");
    let ck = load_latest(&run).unwrap();
    assert_eq!(ck.agent.step, 20);
    // The shapes are those of a fresh agent with the same settings.
    let fresh = Agent::<f32>::new(ck.agent.cfg.clone(), 0).unwrap();
    assert_eq!(ck.agent.actor.shapes(), fresh.actor.shapes());
    assert_eq!(ck.agent.critic.shapes(), fresh.critic.shapes());
    assert_eq!(ck.agent.actor_opt.m.len(), fresh.actor.shapes().len());
    assert!(ck.agent.actor.params().iter().all(|p| p.all_finite()));
    assert_ne!(
        ck.agent.actor, fresh.actor,
        "trained weights, not a fresh init"
    );
    // Saving the loaded state writes the same tensor file.
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join("checkpoint_format")
        .join("resaved");
    let _ = std::fs::remove_dir_all(&out);
    save(&out, &ck.agent, &ck.batcher, &ck.state, None).unwrap();
    let name = "checkpoints/step-0000000020.safetensors";
    assert_eq!(
        std::fs::read(out.join(name)).unwrap(),
        std::fs::read(fixture().join(name)).unwrap(),
        "the codec writes format 1's tensor file unchanged"
    );
    let again = load(&out, 20).unwrap();
    assert_eq!(again.agent, ck.agent);
}

#[test]
fn other_format_numbers_are_refused_clearly() {
    let run = copy_to("format2");
    let j = run.join("checkpoints/step-0000000020.json");
    let text = std::fs::read_to_string(&j).unwrap();
    assert!(text.contains("\"format\":1"), "the fixture is format 1");
    std::fs::write(&j, text.replacen("\"format\":1", "\"format\":2", 1)).unwrap();
    let e = format!("{:#}", load(&run, 20).unwrap_err());
    assert!(
        e.contains("format 2") && e.contains("reads format 1"),
        "{e}"
    );
}

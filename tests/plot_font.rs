//! The font is read at run time: a missing or invalid `$DAC_FONT` must give
//! an error naming the file and the set-up script, not a panic, and a later
//! call with a good font must still work. One test only, because it sets a
//! process-wide environment variable.

use dac::plot::{BarChart, bar_chart};

#[test]
fn missing_or_invalid_font_is_a_clear_error_then_a_good_font_works() {
    let dir = std::env::temp_dir().join(format!("dac-plot-font-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fig = BarChart {
        groups: vec!["g".into()],
        settings: vec!["s".into()],
        means: vec![vec![1.0]],
        width: 300,
        height: 200,
        ..BarChart::default()
    };
    let out = dir.join("bars.png");

    let missing = dir.join("no-such-font.ttf");
    // SAFETY: this test binary has a single test, so no other thread reads
    // the environment while it is changed.
    unsafe { std::env::set_var("DAC_FONT", &missing) };
    let e = bar_chart(&out, &fig).unwrap_err().to_string();
    assert!(e.contains(&missing.display().to_string()), "{e}");
    assert!(e.contains("bash scripts/setup.sh"), "{e}");
    assert!(!out.exists(), "no figure without a font");

    let junk = dir.join("junk.ttf");
    std::fs::write(&junk, b"not a font").unwrap();
    // SAFETY: as above.
    unsafe { std::env::set_var("DAC_FONT", &junk) };
    let e = bar_chart(&out, &fig).unwrap_err().to_string();
    assert!(
        e.contains(&junk.display().to_string()) && e.contains("not a TrueType"),
        "{e}"
    );

    // SAFETY: as above.
    unsafe { std::env::set_var("DAC_FONT", dac::plot::DEFAULT_FONT) };
    bar_chart(&out, &fig).unwrap();
    assert_eq!(
        image::open(&out).unwrap().to_rgb8().dimensions(),
        (300, 200)
    );
}

"""The Python face against the CLI: same files, same numbers; the run
folders both ways; bad input; the GIL and Ctrl-C."""

import _thread
import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import dac
from conftest import SMALL, rollouts, run_dac

PROTOCOL = dict(n_steps=300, eval_every=100, eval_episodes=2, log_every=50)


def cli_train(data, cfg, out, *extra):
    return run_dac(
        "train", "--dataset", data, "--config", cfg, "--steps", 300, "--eval-every", 100,
        "--eval-episodes", 2, "--log-every", 50, "--seed", 3, "--threads", 1, "--out", out, *extra,
    )


def same_run_files(a: Path, b: Path):
    """Every checkpoint's tensors, latest, metrics.csv and eval.csv equal."""
    ta = sorted(p.name for p in (a / "checkpoints").glob("*.safetensors"))
    tb = sorted(p.name for p in (b / "checkpoints").glob("*.safetensors"))
    assert ta == tb and ta, (ta, tb)
    for n in ta:
        assert (a / "checkpoints" / n).read_bytes() == (b / "checkpoints" / n).read_bytes(), n
    for f in ["checkpoints/latest", "metrics.csv", "eval.csv"]:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory, hopper_file, small_toml):
    out = tmp_path_factory.mktemp("cli") / "run"
    cli_train(hopper_file, small_toml, out)
    return out


def test_fit_writes_the_cli_run_folder_byte_for_byte(tmp_path, hopper_file, cli_run):
    model = dac.DAC(seed=3, threads=1, **SMALL)
    steps = []
    hist = model.fit(dac.Dataset.from_file(hopper_file), log_dir=tmp_path / "py", callback=steps.append, **PROTOCOL)
    assert steps == [100, 200, 300]
    same_run_files(tmp_path / "py", cli_run)
    assert [r["step"] for r in hist["eval"]] == [100, 200, 300]
    assert [r["step"] for r in hist["metrics"]] == [50, 100, 150, 200, 250, 300]
    assert model.step == 300 and model.config["hidden"] == 16


def test_precision_bf16_reaches_the_cli_run_byte_for_byte(tmp_path, hopper_file, small_toml):
    """`DAC(precision="bf16")` goes through the one settings path: the same
    run folder as `dac train --config` with `precision = "bf16"`, and not
    the f32 run's."""
    cfg = tmp_path / "bf16.toml"
    cfg.write_text(Path(small_toml).read_text() + 'precision = "bf16"\n')
    cli_train(hopper_file, cfg, tmp_path / "cli16")
    model = dac.DAC(seed=3, threads=1, precision="bf16", **SMALL)
    model.fit(dac.Dataset.from_file(hopper_file), log_dir=tmp_path / "py16", **PROTOCOL)
    same_run_files(tmp_path / "py16", tmp_path / "cli16")
    assert model.config["precision"] == "bf16"
    assert 'precision = "bf16"' in (tmp_path / "py16" / "config.toml").read_text()
    with pytest.raises(ValueError, match="precision"):
        dac.DAC(precision="fp8")


def test_a_cli_run_loads_acts_and_evaluates(cli_run, hopper_file):
    m = dac.DAC.load(cli_run)
    assert m.step == 300
    obs = rollouts(20, seed=5)["observations"]
    a = m.predict(obs)
    assert a.shape == (20, 3) and a.dtype == np.float32
    assert np.all(np.abs(a) <= 1.0)
    # The acting rule is seeded: a second load acts the same.
    assert np.array_equal(dac.DAC.load(cli_run).predict(obs), a)
    assert m.predict(obs[0]).shape == (1, 3)
    s = m.sample(obs[:4], n=5)
    assert s.shape == (4, 5, 3)
    v = m.predict_value(obs[:6], a[:6])
    assert all(v[k].shape == (6,) for k in ("mean", "std", "lcb"))
    assert np.all(v["std"] >= 0) and np.all(v["lcb"] <= v["mean"] + 1e-12)
    rho = m.config["rho"]
    assert np.allclose(v["lcb"], v["mean"] - rho * v["std"])
    # `evaluate` is `dac eval`.
    r = m.evaluate(n_episodes=2)
    cli = run_dac("eval", "--run", cli_run, "--episodes", 2, "--json").stdout
    import json

    assert r == json.loads(cli)["eval"]


def test_record_films_the_runs_evaluation_episodes(tmp_path, cli_run):
    from PIL import Image

    m = dac.DAC.load(cli_run)
    rec = m.record(tmp_path / "v" / "hop.gif", n_episodes=2, size=(64, 48), fps=25)
    ev = m.evaluate(n_episodes=2)
    assert [e["seed"] for e in rec["episodes"]] == [e["seed"] for e in ev["episodes"]]
    assert [e["return"] for e in rec["episodes"]] == [e["ret"] for e in ev["episodes"]]
    assert all(e["frames"] == e["length"] + 1 for e in rec["episodes"])
    with Image.open(tmp_path / "v" / "hop.gif") as im:
        assert im.size == (64, 48) and im.n_frames == rec["frames"]
    import json

    assert json.loads((tmp_path / "v" / "hop.json").read_text()) == rec
    with pytest.raises(dac.DacError, match="WIDTHxHEIGHT|16..=4096"):
        m.record(tmp_path / "x.gif", size=(8, 8))
    with pytest.raises(ValueError, match="run folder"):
        dac.DAC(seed=0).record(tmp_path / "y.gif")


def test_a_python_folder_resumes_in_the_cli_and_ends_as_the_uninterrupted_run(tmp_path, hopper_file, small_toml, cli_run):
    class Stop(Exception):
        pass

    def stop_at_200(step):
        if step == 200:
            raise Stop

    py = tmp_path / "py"
    with pytest.raises(Stop):
        dac.DAC(seed=3, threads=1, **SMALL).fit(
            dac.Dataset.from_file(hopper_file), log_dir=py, callback=stop_at_200, **PROTOCOL
        )
    # save() of the loaded folder writes a second folder the CLI continues.
    saved = tmp_path / "saved"
    dac.DAC.load(py).save(saved)
    for d in (py, saved):
        run_dac("train", "--resume", "--out", d, "--threads", 1)
        same_run_files(d, cli_run)


def test_arrays_make_a_dataset_dac_reads(tmp_path):
    cols = rollouts(400, seed=1)
    # The stream's last row is not cut: it ends nothing, and still has a
    # next state of its own.
    cols["timeouts"][-1] = False
    ds = dac.Dataset.from_arrays(**cols, env="hopper", folder=tmp_path)
    assert len(ds) == 400 and (ds.obs_dim, ds.act_dim) == (11, 3)
    info = ds.info()
    episodes = int(np.sum(cols["terminals"] | cols["timeouts"]))
    assert info["rows"] == 400 and info["episodes"] == episodes
    # Each row's next state is its own next_observations row (a D4RL file
    # would take the following row and lose the last one); timeout rows
    # are left out of the view, as docs/ALGORITHM.md section 6 says.
    assert info["transitions"] == 400 - int(cols["timeouts"].sum())
    # float64 in is the same data.
    ds64 = dac.Dataset.from_arrays(
        **{k: (v.astype(np.float64) if v.dtype == np.float32 else v) for k, v in cols.items()},
        env="hopper", name="again", folder=tmp_path,
    )
    assert ds64.info()["rows"] == 400
    m = dac.DAC(seed=0, threads=1, **SMALL)
    h = m.fit(ds, n_steps=40, eval_every=20, eval_episodes=1, log_every=20, log_dir=tmp_path / "run")
    assert [r["step"] for r in h["eval"]] == [20, 40]


def test_bad_input_raises_the_right_exception_with_the_cli_message(tmp_path, cli_run, hopper_file):
    cols = rollouts(50, seed=2)
    with pytest.raises(ValueError, match="actions: 49 rows, but observations have 50"):
        dac.Dataset.from_arrays(**{**cols, "actions": cols["actions"][:-1]})
    bad = cols["rewards"].copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match="rewards: a value that is not finite"):
        dac.Dataset.from_arrays(**{**cols, "rewards": bad})
    with pytest.raises(ValueError, match="float32 or float64"):
        dac.Dataset.from_arrays(**{**cols, "observations": cols["observations"].astype(np.int32)})
    # Flags are 0/1 (or bool) in every dtype: 2 and 0.5 alike are refused.
    for bad_flag in (2, 0.5):
        t = np.zeros(50, np.asarray(bad_flag).dtype)
        t[9] = bad_flag
        with pytest.raises(ValueError, match=f"terminals: row 9 is {bad_flag}, expected a 0/1 flag"):
            dac.Dataset.from_arrays(**{**cols, "terminals": t})
    with pytest.raises(ValueError, match="hiddn"):
        dac.DAC(hiddn=3)
    with pytest.raises(ValueError, match="unknown preset"):
        dac.DAC(preset="hopper-nothing")
    with pytest.raises(ValueError, match="obs_dim"):
        dac.DAC(obs_dim=4)
    with pytest.raises(FileNotFoundError, match="nope.hdf5"):
        dac.Dataset.from_file(tmp_path / "nope.hdf5")
    with pytest.raises(FileNotFoundError):
        dac.DAC.load(tmp_path / "no-run")
    m = dac.DAC.load(cli_run)
    with pytest.raises(ValueError, match="observations: 4 columns, the model's are 11"):
        m.predict(np.zeros((2, 4), np.float32))
    with pytest.raises(dac.DacError, match="not trained"):
        dac.DAC().predict(np.zeros((1, 11), np.float32))
    # A damaged checkpoint: the CLI's message.
    broken = tmp_path / "broken"
    m.save(broken)
    for p in (broken / "checkpoints").glob("*.json"):
        p.write_text("{not json")
    with pytest.raises(dac.DacError, match="not a readable dac checkpoint"):
        dac.DAC.load(broken)


def test_the_gil_is_released_while_fit_trains(tmp_path, hopper_file):
    ticks = []
    stop = threading.Event()

    def tick():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    t = threading.Thread(target=tick)
    t.start()
    start = time.perf_counter()
    dac.DAC(seed=0, threads=1, hidden=64, n_q=4, batch_size=64).fit(
        # 1000 steps: long enough (over 0.5 s) to show a starved ticker even
        # on the fastest host seen (300 steps took 0.40 s there).
        dac.Dataset.from_file(hopper_file), n_steps=1000, eval_every=1000, eval_episodes=1, log_dir=tmp_path / "r"
    )
    elapsed = time.perf_counter() - start
    stop.set()
    t.join()
    during = [x for x in ticks if start <= x <= start + elapsed]
    assert elapsed > 0.5, elapsed
    # A held GIL would starve the ticker for the whole fit.
    gaps = np.diff(during)
    assert len(during) > 0.3 * elapsed / 0.001 * 0.5 and gaps.max() < 0.25, (len(during), elapsed, gaps.max())


def test_ctrl_c_stops_fit_within_a_second_and_the_newest_checkpoint_loads(tmp_path, hopper_file):
    out = tmp_path / "run"
    timer = threading.Timer(1.5, _thread.interrupt_main)
    timer.start()
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        dac.DAC(seed=0, threads=1, **SMALL).fit(
            dac.Dataset.from_file(hopper_file), n_steps=10_000_000, eval_every=500, eval_episodes=1,
            log_every=50, log_dir=out,
        )
    late = time.perf_counter() - t0 - 1.5
    assert late < 1.0, late
    # The steps since the last evaluation are kept: a checkpoint at the
    # step it stopped at.
    m = dac.DAC.load(out)
    assert m.step > 0


def test_ctrl_c_before_the_first_evaluation_leaves_a_run_that_resumes_exactly(tmp_path, hopper_file, small_toml):
    protocol = ["--steps", 100000, "--eval-every", 50000, "--eval-episodes", 1, "--log-every", 50, "--seed", 3]
    whole = tmp_path / "whole"
    run_dac("train", "--dataset", hopper_file, "--config", small_toml, *protocol, "--threads", 1, "--out", whole)
    out = tmp_path / "stopped"
    timer = threading.Timer(1.0, _thread.interrupt_main)
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        dac.DAC(seed=3, threads=1, **SMALL).fit(
            dac.Dataset.from_file(hopper_file), n_steps=100000, eval_every=50000, eval_episodes=1,
            log_every=50, log_dir=out, verbose=False,
        )
    m = dac.DAC.load(out)
    assert 0 < m.step < 50000, m.step
    run_dac("train", "--resume", "--out", out, "--threads", 1)
    for f in ["metrics.csv", "eval.csv", "checkpoints/step-0000050000.safetensors", "checkpoints/step-0000100000.safetensors"]:
        assert (out / f).read_bytes() == (whole / f).read_bytes(), f


def test_a_kitchen_dataset_in_the_gym_flavour(tmp_path):
    # Minari's flattened kitchen observation (81 = 11 + 11 + 59 for the
    # complete tasks): from arrays it needs flavour="gym-v1", as
    # `dac train --flavour gym-v1` does; without it the size is refused.
    rng = np.random.default_rng(0)
    n = 300
    cols = dict(
        observations=rng.normal(size=(n, 81)).astype(np.float32),
        actions=rng.uniform(-1, 1, size=(n, 9)).astype(np.float32),
        rewards=np.zeros(n, np.float32),
        next_observations=rng.normal(size=(n, 81)).astype(np.float32),
        terminals=np.zeros(n, bool),
    )
    m = dac.DAC(seed=0, threads=1, **SMALL)
    plain = dac.Dataset.from_arrays(**cols, env="kitchen", name="kitchen-arrays", folder=tmp_path)
    with pytest.raises(dac.DacError, match="gives 60 .*--flavour gym-v1"):
        m.fit(plain, n_steps=20, eval_every=20, eval_episodes=1, log_every=20, log_dir=tmp_path / "bad")
    ds = dac.Dataset.from_arrays(
        **cols, env="kitchen", name="kitchen-arrays-gym", folder=tmp_path, flavour="gym-v1"
    )
    assert ds.flavour == "gym-v1"
    h = m.fit(ds, n_steps=20, eval_every=20, eval_episodes=1, log_every=20, log_dir=tmp_path / "run")
    assert h["eval"][0]["tasks_completed"] == 0.0
    cfg = (tmp_path / "run" / "config.toml").read_text()
    assert 'flavour = "gym-v1"' in cfg and "obs_dim = 81" in cfg
    with pytest.raises(ValueError, match="unknown flavour 'gym-v9'"):
        dac.Dataset.from_arrays(**cols, env="kitchen", name="x", folder=tmp_path, flavour="gym-v9")


def test_python_errors_and_files_speak_python(tmp_path, hopper_file, cli_run, monkeypatch):
    import gc
    import os
    import tempfile

    cols = rollouts(60, seed=3)
    # A name is a file name in `folder`, never a path out of it.
    for bad in ("../../x", "a/b", ".."):
        with pytest.raises(ValueError, match="must be a plain file name"):
            dac.Dataset.from_arrays(**cols, env="hopper", name=bad, folder=tmp_path / "in")
    assert not (tmp_path / "x.hdf5").exists() and not (tmp_path.parent / "x.hdf5").exists()

    # The temporary folder of arrays lives as long as the dataset and the
    # model trained on it, and one a killed process left is cleaned up.
    root = tmp_path / "tmp"
    root.mkdir()
    monkeypatch.setenv("TMPDIR", str(root))
    tempfile.tempdir = None
    dead = root / "dac-arrays-999999999-0"
    dead.mkdir()
    ds = dac.Dataset.from_arrays(**cols, env="hopper")
    assert not dead.exists()
    folder = Path(ds.path).parent
    assert folder.parent == root and folder.is_dir()
    m = dac.DAC(seed=0, threads=1, **SMALL)
    m.fit(ds, n_steps=20, eval_every=20, eval_episodes=1, log_every=10, log_dir=tmp_path / "run")
    del ds
    gc.collect()
    assert folder.is_dir(), "the model still trains on it"
    del m
    gc.collect()
    assert not folder.exists()
    tempfile.tempdir = None

    # The rule of the rewards, and the CLI's flags in Python's words.
    m = dac.DAC(seed=0, threads=1, **SMALL)
    m.fit(dac.Dataset.from_file(hopper_file), n_steps=20, eval_every=20, eval_episodes=1, log_every=10,
          log_dir=tmp_path / "none", reward_shaping="none")
    assert 'reward_shaping = "none"' in (tmp_path / "none" / "config.toml").read_text()
    with pytest.raises(ValueError, match="reward_shaping: unknown"):
        dac.DAC(**SMALL).fit(dac.Dataset.from_file(hopper_file), n_steps=20, reward_shaping="scaled")
    with pytest.raises(FileExistsError) as e:
        dac.DAC(seed=0, threads=1, **SMALL).fit(dac.Dataset.from_file(hopper_file), n_steps=20,
                                                log_dir=cli_run)
    assert "choose another log_dir" in str(e.value) and "--" not in str(e.value)
    with pytest.raises(NotADirectoryError, match="not a run folder"):
        dac.DAC.load(hopper_file)
    with pytest.raises(dac.DacError) as e:
        dac.DAC(preset="walker2d-medium", **SMALL).fit(dac.Dataset.from_file(hopper_file, env="hopper"),
                                                       n_steps=20, log_dir=tmp_path / "w")
    assert "preset=walker2d-medium is for another task than env=hopper" in str(e.value), str(e.value)
    assert os.path.isdir(cli_run)


def test_version_attributes_and_the_error_name(hopper_file):
    assert dac.__version__ == run_dac("--version").stdout.split()[-1]
    m = dac.DAC(hidden=16)
    with pytest.raises(AttributeError, match=r"DAC\(hidden=...\)"):
        m.hidden = 32
    assert dac.DacError.__module__ == "dac" and dac.DacError.__name__ == "DacError"
    with pytest.raises(dac.DacError) as e:
        dac.DAC().predict(np.zeros((1, 11), np.float32))
    assert type(e.value).__module__ + "." + type(e.value).__name__ == "dac.DacError"


def test_predict_is_a_function_of_the_state_unless_asked_otherwise(cli_run):
    obs = rollouts(12, seed=6)["observations"]
    m = dac.DAC.load(cli_run)
    a = m.predict(obs)
    # The same state gets the same action alone, in another batch order,
    # in a second call and after another load.
    assert np.array_equal(m.predict(obs[3:4]), a[3:4])
    assert np.array_equal(m.predict(obs[::-1]), a[::-1])
    assert np.array_equal(m.predict(obs), a)
    assert np.array_equal(dac.DAC.load(cli_run).predict(obs), a)
    # ... and with one worker thread or two.
    assert np.array_equal(dac.DAC.load(cli_run, threads=1).predict(obs), a)
    assert np.array_equal(dac.DAC.load(cli_run, threads=2).predict(obs), a)
    assert not np.array_equal(m.predict(obs, seed=1), a), "another seed, other candidates"
    # The stochastic rule: calls differ; a seed makes one reproducible.
    s1, s2 = m.predict(obs, deterministic=False), m.predict(obs, deterministic=False)
    assert not np.array_equal(s1, s2)
    assert np.array_equal(m.predict(obs, deterministic=False, seed=4), m.predict(obs, deterministic=False, seed=4))


def test_fit_shows_its_progress_unless_told_not_to(tmp_path, hopper_file, capsys, monkeypatch):
    ds = dac.Dataset.from_file(hopper_file)
    kw = dict(n_steps=60, eval_every=30, eval_episodes=1, log_every=10)
    dac.DAC(seed=0, threads=1, **SMALL).fit(ds, log_dir=tmp_path / "log", **kw)
    err = capsys.readouterr().err
    # In a log: one line per evaluation, with the step, the rate and the score.
    lines = [l for l in err.splitlines() if l.startswith("dac fit: ")]
    assert [l.split(" | ")[0] for l in lines] == ["dac fit: step 30/60", "dac fit: step 60/60"], err
    assert "updates/s" in lines[-1] and "score" in lines[-1] and "critic loss" in lines[-1]
    dac.DAC(seed=0, threads=1, **SMALL).fit(ds, log_dir=tmp_path / "quiet", verbose=False, **kw)
    assert "dac fit" not in capsys.readouterr().err
    # In a notebook (its kernel loaded): one line rewritten in place.
    import sys
    import types

    monkeypatch.setitem(sys.modules, "ipykernel", types.ModuleType("ipykernel"))
    dac.DAC(seed=0, threads=1, **SMALL).fit(ds, log_dir=tmp_path / "nb", **kw)
    err = capsys.readouterr().err
    assert err.count("\r") >= 2 and err.endswith("\n") and "step 60/60" in err


def test_tensorboard_false_writes_no_event_file_and_help_names_the_makers(tmp_path, hopper_file):
    kw = dict(n_steps=20, eval_every=20, eval_episodes=1, log_every=10, verbose=False)
    dac.DAC(seed=0, threads=1, **SMALL).fit(dac.Dataset.from_file(hopper_file), log_dir=tmp_path / "on", **kw)
    dac.DAC(seed=0, threads=1, **SMALL).fit(dac.Dataset.from_file(hopper_file), log_dir=tmp_path / "off",
                                            tensorboard=False, **kw)
    assert list((tmp_path / "on").glob("events.out.tfevents.*"))
    assert not list((tmp_path / "off").glob("events.out.tfevents.*"))
    assert (tmp_path / "on" / "metrics.csv").read_bytes() == (tmp_path / "off" / "metrics.csv").read_bytes()
    assert "Dataset.from_file(path)" in dac.Dataset.__doc__.split("\n\n")[0]


def test_a_trained_model_keeps_training(tmp_path, hopper_file, cli_run):
    import shutil

    ds = dac.Dataset.from_file(hopper_file)
    kw = dict(eval_every=20, eval_episodes=1, log_every=10, verbose=False)
    # With a constant learning rate, 20 + 20 steps are the 40-step run.
    m = dac.DAC(seed=0, threads=1, cosine_decay=False, **SMALL)
    m.fit(ds, n_steps=20, log_dir=tmp_path / "twice", **kw)
    h = m.fit(ds, n_steps=20, verbose=False)
    assert m.step == 40 and [r["step"] for r in h["eval"]] == [20, 40]
    once = dac.DAC(seed=0, threads=1, cosine_decay=False, **SMALL)
    once.fit(ds, n_steps=40, log_dir=tmp_path / "once", **kw)
    for f in ["metrics.csv", "eval.csv"]:
        assert (tmp_path / "twice" / f).read_bytes() == (tmp_path / "once" / f).read_bytes(), f
    assert "[[run.length_history]]" in (tmp_path / "twice" / "config.toml").read_text()
    # A continuing fit keeps its run's protocol and folder.
    with pytest.raises(ValueError, match="eval_every: a continuing fit keeps its run's protocol"):
        m.fit(ds, n_steps=20, eval_every=5)
    with pytest.raises(ValueError, match="continues in its own folder"):
        m.fit(ds, n_steps=20, log_dir=tmp_path / "elsewhere")
    # A loaded model continues with its own settings (hidden = 16 here, not
    # the preset's 256); new_run=True starts a new run with them.
    copy = tmp_path / "copy"
    shutil.copytree(cli_run, copy)
    loaded = dac.DAC.load(copy)
    before = loaded.step
    loaded.fit(ds, n_steps=50, verbose=False)
    assert loaded.step == before + 50 and dac.DAC.load(copy).step == before + 50
    text = (copy / "config.toml").read_text()
    assert "hidden = 16" in text and f"to_steps = {before + 50}" in text, text
    loaded.fit(ds, n_steps=20, log_dir=tmp_path / "fresh", new_run=True, **kw)
    text = (tmp_path / "fresh" / "config.toml").read_text()
    assert "hidden = 16" in text and "ensemble = 2" in text and loaded.step == 20, text


def test_callbacks_of_d3rlpys_form(tmp_path, hopper_file):
    seen = []
    dac.DAC(seed=0, threads=1, **SMALL).fit(
        dac.Dataset.from_file(hopper_file), n_steps=40, eval_every=20, eval_episodes=1, log_every=10,
        log_dir=tmp_path / "cb", verbose=False, callback=lambda model, step, metrics: seen.append(
            (model.step, step, metrics["step"], "critic_loss" in metrics, "eval_normalized_score" in metrics)),
    )
    assert seen == [(20, 20, 20, True, True), (40, 40, 40, True, True)], seen
    with pytest.raises(TypeError, match="callback"):
        dac.DAC(seed=0, threads=1, **SMALL).fit(
            dac.Dataset.from_file(hopper_file), n_steps=20, eval_every=20, eval_episodes=1,
            log_dir=tmp_path / "bad", verbose=False, callback=lambda a, b: None,
        )


def test_the_stubs_are_the_extension(tmp_path):
    import subprocess
    import sys

    env = dict(os.environ, MYPY_CACHE_DIR=str(tmp_path / "cache"))
    r = subprocess.run([sys.executable, "-m", "mypy.stubtest", "dac._dac"],
                       capture_output=True, text=True, cwd=tmp_path, env=env)
    assert r.returncode == 0 and "Success" in r.stdout, r.stdout + r.stderr


def test_arrays_without_next_states_are_an_episode_stream(tmp_path):
    import h5py

    cols = rollouts(300, seed=8)
    del cols["next_observations"]
    ds = dac.Dataset.from_arrays(**cols, env="hopper", folder=tmp_path / "a")
    # The same arrays as a D4RL file (no next_observations key): one view.
    f = tmp_path / "b" / "hopper-arrays.hdf5"
    f.parent.mkdir()
    with h5py.File(f, "w") as h:
        for k, v in cols.items():
            h[k] = v
    d4rl = dac.Dataset.from_file(f, env="hopper")
    a, b = ds.info(), d4rl.info()
    for k in ("rows", "transitions", "episodes", "terminals", "timeouts"):
        assert a[k] == b[k], (k, a[k], b[k])
    # A row's next state is the following row: the view has fewer
    # transitions than rows (each timeout row and the stream's end).
    assert a["transitions"] == 300 - int(cols["timeouts"].sum())
    kw = dict(n_steps=20, eval_every=20, eval_episodes=1, log_every=10, verbose=False)
    dac.DAC(seed=0, threads=1, **SMALL).fit(ds, log_dir=tmp_path / "ra", **kw)
    dac.DAC(seed=0, threads=1, **SMALL).fit(d4rl, log_dir=tmp_path / "rb", **kw)
    assert (tmp_path / "ra" / "metrics.csv").read_bytes() == (tmp_path / "rb" / "metrics.csv").read_bytes()

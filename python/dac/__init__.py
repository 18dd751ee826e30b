"""dac: Diffusion Actor-Critic (ICLR 2025) for offline RL, fast on CPUs.

The Rust core of the `dac` command from Python: train on D4RL/Minari files
or your own arrays, act, evaluate, and read or write the run folders
`dac train` writes (the same files, the same numbers).

    import dac
    data = dac.Dataset.from_file("hopper-medium-replay-v2.hdf5")
    model = dac.DAC(seed=0, hidden=64)
    history = model.fit(data, n_steps=2000, eval_every=500, log_dir="runs/py")
    actions = model.predict(observations)          # (B, act_dim), in [-1, 1]

`fit` is `dac train`: the paper's protocol (2M updates by default,
evaluations of 10 episodes every 10k, the score the mean normalised return
of the last 5), its folder the CLI's run folder. `predict` is DAC's acting
rule: N_a candidates from the diffusion policy, the one the target critics
score highest. (The equations, in the repository: docs/ALGORITHM.md.)
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from . import _dac
from ._dac import DEFAULT_MAX_EPISODE_STEPS, MAX_EPISODE_STEPS, DacError

__all__ = ["DAC", "Dataset", "DacError", "eval_seeds", "start_like_dac", "__version__"]
__version__: str = _dac.__version__

eval_seeds = _dac.eval_seeds


def _float_rows(name: str, a: Any, ndim: int) -> np.ndarray:
    """`a` as a C-contiguous float32 array of `ndim` dimensions (float32 or
    float64 in; anything else is a ValueError naming the array)."""
    arr = np.asarray(a)
    if arr.dtype.kind != "f" or arr.dtype.itemsize not in (4, 8):
        raise ValueError(f"{name}: float32 or float64 values expected, got {arr.dtype}")
    if arr.ndim != ndim:
        raise ValueError(f"{name}: {ndim}-d array expected, got shape {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float32)


def _flags(name: str, a: Any, n: int) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim != 1:
        raise ValueError(f"{name}: 1-d array expected, got shape {arr.shape}")
    if arr.dtype.kind in "fiu" and not np.all(np.isin(arr, (0, 1))):
        bad = int(np.flatnonzero(~np.isin(arr, (0, 1)))[0])
        raise ValueError(f"{name}: row {bad} is {arr[bad]}, expected a 0/1 flag (or bool)")
    return np.ascontiguousarray(arr.astype(bool))


def _flatten_obs(o: Any) -> np.ndarray:
    """A Gymnasium observation as flat float64, as the Rust reader flattens
    a Minari file's: arrays raveled; a Dict whose `achieved_goal` is one
    array (AntMaze) as [achieved_goal, observation], D4RL's layout; any
    other Dict concatenated in sorted-key order (as Minari flattens)."""
    if isinstance(o, dict):
        goal = o.get("achieved_goal")
        if goal is not None and not isinstance(goal, dict) and "observation" in o:
            return np.concatenate([_flatten_obs(goal), _flatten_obs(o["observation"])])
        return np.concatenate([_flatten_obs(o[k]) for k in sorted(o)])
    return np.asarray(o, dtype=np.float64).ravel()


class _EnvAdapter:
    """A Gymnasium environment as dac's Rust core steps it: flat float64
    observations, `reset(seed)`, `step(action) -> (obs, reward, terminated,
    truncated, success)` with `success` from `info["success"]` or
    `info["is_success"]`. Actions arrive in [-1, 1]; environments whose
    action space has other bounds should be wrapped in
    `gymnasium.wrappers.RescaleAction(env, -1, 1)`. Episodes end at
    `max_episode_steps`: the one given, else the environment's own time
    limit (its spec's), else DEFAULT_MAX_EPISODE_STEPS."""

    def __init__(self, env: Any, max_episode_steps: Optional[int] = None) -> None:
        self.env = env
        space = env.action_space
        shape = getattr(space, "shape", None)
        if not shape or len(shape) != 1:
            raise ValueError(f"the environment's action space must be a 1-d Box, got {space}")
        self.act_dim = int(shape[0])
        self._shape = shape
        first, _ = env.reset(seed=0)
        self.obs_dim = int(_flatten_obs(first).size)
        spec = getattr(env, "spec", None)
        limit = getattr(spec, "max_episode_steps", None) if spec is not None else None
        if max_episode_steps is not None:
            limit = max_episode_steps
        self.max_episode_steps = int(limit) if limit else DEFAULT_MAX_EPISODE_STEPS
        if not 1 <= self.max_episode_steps <= MAX_EPISODE_STEPS:
            raise ValueError(
                f"max_episode_steps={self.max_episode_steps}: must be in 1..={MAX_EPISODE_STEPS}, "
                "the longest episode dac runs"
            )

    def reset(self, seed: int) -> list:
        obs, _ = self.env.reset(seed=int(seed))
        return _flatten_obs(obs).tolist()

    def step(self, action: list) -> tuple:
        a = np.asarray(action, dtype=self.env.action_space.dtype or np.float32).reshape(self._shape)
        obs, r, term, trunc, info = self.env.step(a)
        success = bool(info.get("success", info.get("is_success", False))) if isinstance(info, dict) else False
        return _flatten_obs(obs).tolist(), float(r), bool(term), bool(trunc), success


def _env_factory(env: Any, max_episode_steps: Optional[int] = None) -> Callable[[int], list]:
    """`make(n) -> [adapter, ...]` from a Gymnasium env (copied with
    `gymnasium.make(env.spec)`), a callable returning one new env, or a
    list of envs; episodes bounded as `_EnvAdapter` bounds them."""
    if isinstance(env, (list, tuple)):
        envs = list(env)

        def from_list(n: int) -> list:
            if len(envs) < n:
                raise ValueError(f"{len(envs)} environments given for {n} episodes")
            return [_EnvAdapter(e, max_episode_steps) for e in envs[:n]]

        return from_list
    if callable(env) and not hasattr(env, "step"):
        return lambda n: [_EnvAdapter(env(), max_episode_steps) for _ in range(n)]
    spec = getattr(env, "spec", None)
    if spec is None:
        raise ValueError("an environment without a spec cannot be copied: pass a factory (lambda: make_env())")
    import gymnasium as gym

    # Fresh copies every time: the fine-tuning environment and the
    # evaluation ones must not share a simulator.
    return lambda n: [_EnvAdapter(gym.make(spec), max_episode_steps) for _ in range(n)]


class Dataset:
    """An offline dataset, as `dac train` reads it. Make one with
    `Dataset.from_file(path)` (a D4RL HDF5 file or a Minari folder),
    `Dataset.from_arrays(observations, actions, rewards,
    next_observations, terminals)` or `Dataset.from_minari(dataset)`; its
    `info()` is `dac dataset info`'s summary."""

    def __init__(self, inner: "_dac.Dataset") -> None:
        self._inner = inner

    @staticmethod
    def from_file(
        path: "str | os.PathLike[str]", env: Optional[str] = None, flavour: Optional[str] = None
    ) -> "Dataset":
        """A D4RL HDF5 file or a Minari dataset folder (the task, preset and
        environment come from its metadata or name; `env` names the task
        where neither says it; `flavour`, "d4rl" or "gym-v1", the pen's or
        kitchen's rules, as `dac train --flavour`)."""
        inner = _dac.Dataset.from_file(Path(path), env)
        return Dataset(inner.with_flavour(flavour) if flavour else inner)

    @staticmethod
    def from_arrays(
        observations: Any,
        actions: Any,
        rewards: Any,
        next_observations: Any = None,
        terminals: Any = None,
        timeouts: Any = None,
        env: Optional[str] = None,
        name: Optional[str] = None,
        folder: "Optional[str | os.PathLike[str]]" = None,
        flavour: Optional[str] = None,
    ) -> "Dataset":
        """Transitions as arrays: observations and next_observations (N,
        obs_dim), actions (N, act_dim), rewards (N,), terminals and timeouts
        (N,) flags (timeouts: the episode was cut after this step; default
        none). Each row's next state is its own next_observations row; with
        `next_observations=None` (an episode stream, as d3rlpy's
        MDPDataset takes it) it is the following row of its episode, and
        the stream's last row, which has none, is left out of training.

        The arrays are written to `folder/<name>.hdf5` (a D4RL-layout file;
        default: a new folder under the system's temporary directory), the
        file `fit` trains on; `name` is how dac recognises the task and
        preset, as for any file (default: `<env>-arrays`); `flavour` as in
        `from_file`."""
        obs = _float_rows("observations", observations, 2)
        act = _float_rows("actions", actions, 2)
        rew = _float_rows("rewards", rewards, 1)
        nxt = None if next_observations is None else _float_rows("next_observations", next_observations, 2)
        n = obs.shape[0]
        if terminals is None:
            raise ValueError("terminals: the (N,) flags of the episodes' ends are required")
        term = _flags("terminals", terminals, n)
        tout = np.zeros(n, bool) if timeouts is None else _flags("timeouts", timeouts, n)
        name = name or (f"{env}-arrays" if env else "arrays")
        inner = _dac.Dataset.from_arrays(
            obs, act, rew, nxt, term, tout, env, name, None if folder is None else Path(folder)
        )
        return Dataset(inner.with_flavour(flavour) if flavour else inner)

    @staticmethod
    def from_minari(dataset: Any, folder: "Optional[str | os.PathLike[str]]" = None) -> "Dataset":
        """A dataset from `minari.load_dataset(...)`. One stored as HDF5 is
        read from its folder exactly as `Dataset.from_file` reads it (with
        its metadata: task, environment, references); others (Minari's arrow
        storage) are read episode by episode (Dict observations flattened
        in sorted-key order) into `from_arrays`, the task from its
        environment's id."""
        storage = getattr(dataset, "storage", None)
        data_path = getattr(storage, "data_path", None)
        if data_path is not None and (Path(data_path) / "main_data.hdf5").exists():
            return Dataset.from_file(Path(data_path).parent)
        cols = {k: [] for k in ["observations", "actions", "rewards", "next_observations", "terminals", "timeouts"]}
        for ep in dataset.iterate_episodes():
            obs = ep.observations
            if isinstance(obs, dict):
                flat = np.stack([_flatten_obs({k: v[i] for k, v in obs.items()}) for i in range(len(ep.rewards) + 1)])
            else:
                flat = np.asarray(obs, np.float64).reshape(len(ep.rewards) + 1, -1)
            cols["observations"].append(flat[:-1])
            cols["next_observations"].append(flat[1:])
            cols["actions"].append(np.asarray(ep.actions, np.float64).reshape(len(ep.rewards), -1))
            cols["rewards"].append(np.asarray(ep.rewards, np.float64))
            cols["terminals"].append(np.asarray(ep.terminations, bool))
            cols["timeouts"].append(np.asarray(ep.truncations, bool))
        if not cols["rewards"]:
            raise ValueError("the Minari dataset has no episodes")
        arrays = {k: np.concatenate(v) for k, v in cols.items()}
        env_id = ""
        try:
            env_id = dataset.spec.env_spec.id
        except AttributeError:
            pass
        task = None
        for name, t in [("hopper", "hopper"), ("walker2d", "walker2d"), ("halfcheetah", "halfcheetah"),
                        ("antmaze", "antmaze"), ("adroithandpen", "pen"), ("frankakitchen", "kitchen")]:
            if name in env_id.lower().replace("_", ""):
                task = t
        ds_id = getattr(dataset.spec, "dataset_id", "minari").replace("/", "-")
        # gymnasium-robotics' pen and kitchen: their gym-v1 flavour.
        flavour = "gym-v1" if task in ("pen", "kitchen") else None
        return Dataset.from_arrays(**arrays, env=task or "custom", name=ds_id, folder=folder, flavour=flavour)

    def info(self) -> dict:
        """What `dac dataset info --json` prints, as a dict."""
        return json.loads(self._inner.info_json())

    @property
    def path(self) -> Path:
        """The file `fit` trains on."""
        return Path(self._inner.path)

    @property
    def flavour(self) -> Optional[str]:
        """The pen's or kitchen's rules given (`d4rl`, `gym-v1`), if any."""
        return self._inner.flavour

    @property
    def obs_dim(self) -> int:
        """Observation size."""
        return self._inner.obs_dim

    @property
    def act_dim(self) -> int:
        """Action size."""
        return self._inner.act_dim

    def __len__(self) -> int:
        return len(self._inner)

    def __repr__(self) -> str:
        return repr(self._inner)


class DAC:
    """The DAC learner: a diffusion policy with soft Q-guidance and an
    ensemble of critics with LCB targets.

    `preset` is a task's settings from the paper (`hopper-medium-replay`,
    `antmaze-large-play`, `pen-human`, ...: eta, rho, the guidance
    threshold b and the rest per dataset; default: the dataset's, else the
    paper's defaults), `settings` any
    `DacConfig` key (`hidden=64`, `rho=1.5`, ...): unknown keys and bad
    values raise ValueError naming the key."""

    __slots__ = ("_inner",)

    def __init__(
        self,
        preset: Optional[str] = None,
        seed: int = 0,
        threads: Optional[int] = None,
        **settings: Any,
    ) -> None:
        self._inner = _dac.Learner(preset, seed, threads, settings)

    def __setattr__(self, name: str, value: Any) -> None:
        # A setting set as an attribute would change nothing: say so.
        if name != "_inner":
            raise AttributeError(
                f"DAC.{name} cannot be set: settings are given when the model is made "
                f"(DAC({name}=...)); a trained model's settings are its own"
            )
        object.__setattr__(self, name, value)

    @staticmethod
    def load(path: "str | os.PathLike[str]", threads: Optional[int] = None) -> "DAC":
        """Any `dac train` run folder (or one `save` wrote): its settings
        and newest checkpoint; `threads` workers act and keep training
        (default: all cores)."""
        m = DAC.__new__(DAC)
        m._inner = _dac.Learner.load(Path(path), threads)
        return m

    def fit(
        self,
        dataset: Dataset,
        n_steps: int,
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        log_every: Optional[int] = None,
        log_dir: "Optional[str | os.PathLike[str]]" = None,
        callback: Optional[Callable[..., Any]] = None,
        eval_env: Any = None,
        finetune_at: Optional[int] = None,
        buffer_size: Optional[int] = None,
        reward_shaping: Optional[str] = None,
        verbose: bool = True,
        tensorboard: bool = True,
        new_run: bool = False,
    ) -> dict:
        """`dac train` on `dataset` for `n_steps` updates, evaluating (and
        checkpointing) every `eval_every` steps (default: n_steps // 10)
        into `log_dir` (default: a new folder under the system's temporary
        directory): the CLI's run folder, byte for byte. Evaluations run in
        dac's simulator of the dataset's task, or in `eval_env` (a
        Gymnasium env, copied per episode with `gymnasium.make(env.spec)`,
        a factory returning a new env, or a list of envs) when given, which
        a dataset of another task (`env="custom"`) needs. `finetune_at=K`
        fine-tunes online from update K on (`dac train --finetune-at`: one
        environment step per update, batches from a ring buffer that starts
        with the dataset) in that environment, with a buffer of
        `buffer_size` rows. `reward_shaping` is the rule of the dataset's
        rewards (`iql_locomotion`, the task's default, `antmaze_minus_one`,
        `antmaze_scaled`, `antmaze_minus_quarter`, `antmaze_x100` or
        `none`; `dac train --reward-shaping`). `callback(model, step,
        metrics)` runs after each evaluation (d3rlpy's form; `metrics` the
        latest metrics.csv and eval.csv rows as one dict), or
        `callback(step)` for a function of one argument. With `verbose` (the default) a progress line on
        stderr shows the step, updates/s, the time left and the latest
        losses and score: rewritten in place in a terminal or notebook, one
        line per evaluation in a log. `tensorboard=False` writes no
        TensorBoard event file (`dac train --no-tensorboard`).

        A model that has trained (here or loaded) keeps training: `fit`
        continues its run in its own folder for `n_steps` more updates,
        with its settings and protocol (eval_every, eval_episodes,
        log_every as the run has them), the cosine horizon of its learning
        rates stretched to the new end (`dac train --resume --steps N`;
        the steps before keep their rates). `new_run=True` starts a new
        run instead, with the model's own settings, in a new `log_dir`.
        Defaults of a new run: `eval_every` n_steps // 10, `eval_episodes`
        10, `log_every` 1000.
        Returns the history: {"metrics": metrics.csv rows, "eval": eval.csv
        rows, "online": online.csv rows}. Ctrl-C stops the run at its next
        step and raises KeyboardInterrupt; every checkpoint on disk is
        whole."""
        for step in self.fitter(
            dataset, n_steps, eval_every, eval_episodes, log_every, log_dir, eval_env, finetune_at, buffer_size,
            reward_shaping, verbose, tensorboard, new_run,
        ):
            if callback is not None:
                _call_back(callback, self, step)
        return self.history()

    def fitter(
        self,
        dataset: Dataset,
        n_steps: int,
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        log_every: Optional[int] = None,
        log_dir: "Optional[str | os.PathLike[str]]" = None,
        eval_env: Any = None,
        finetune_at: Optional[int] = None,
        buffer_size: Optional[int] = None,
        reward_shaping: Optional[str] = None,
        verbose: bool = True,
        tensorboard: bool = True,
        new_run: bool = False,
    ):
        """`fit` as a generator: yields the step after every evaluation (the
        model then holds that step's checkpoint: predict, evaluate or stop
        there; a stopped run continues with `dac train --resume`)."""
        if not isinstance(dataset, Dataset):
            raise ValueError("dataset: a dac.Dataset expected (Dataset.from_file / from_arrays)")
        if self.run_dir is not None and not new_run:
            yield from self._continue(
                dataset, n_steps, eval_every, eval_episodes, log_every, log_dir, eval_env, finetune_at,
                buffer_size, reward_shaping, verbose,
            )
            return
        if self.run_dir is not None:
            self._inner.adopt_model_settings()
        if log_dir is None:
            import tempfile

            log_dir = tempfile.mkdtemp(prefix="dac-fit-")
        if finetune_at is not None and isinstance(eval_env, (list, tuple)):
            raise ValueError(
                "eval_env: fine-tuning needs an environment of its own besides the evaluation's: "
                "pass a factory or an env with a spec, not a list"
            )
        envs = None if eval_env is None else _env_factory(eval_env)
        self._inner.fit_begin(
            dataset._inner, int(n_steps), Path(log_dir), eval_every, eval_episodes, log_every,
            finetune_at, buffer_size, envs, reward_shaping, bool(tensorboard),
        )
        yield from self._chunks(_Progress(Path(log_dir), int(n_steps)) if verbose else None)

    def _continue(self, dataset, n_steps, eval_every, eval_episodes, log_every, log_dir, eval_env, finetune_at,
                  buffer_size, reward_shaping, verbose):
        """`fitter` on a model that has trained: its own run, longer."""
        run = Path(self.run_dir)
        if log_dir is not None and Path(log_dir).resolve() != run.resolve():
            raise ValueError(
                f"log_dir: this model has trained and continues in its own folder {run}; "
                "fit(..., new_run=True) trains a new run elsewhere"
            )
        given = [k for k, v in [("eval_every", eval_every), ("eval_episodes", eval_episodes),
                                ("log_every", log_every), ("finetune_at", finetune_at),
                                ("buffer_size", buffer_size), ("reward_shaping", reward_shaping)] if v is not None]
        if given:
            raise ValueError(
                f"{', '.join(given)}: a continuing fit keeps its run's protocol ({run / 'config.toml'}); "
                "fit(..., new_run=True) trains a new run with other values"
            )
        envs = None if eval_env is None else _env_factory(eval_env)
        total = self._inner.fit_continue(dataset._inner, int(n_steps), envs)
        yield from self._chunks(_Progress(run, int(total), start=self.step) if verbose else None)

    def _chunks(self, progress: "Optional[_Progress]"):
        """The set-up fit, evaluation by evaluation: yields each step,
        `progress` shown while it trains and after each evaluation."""
        finished = False
        while not finished:
            step, finished = self._inner.fit_next(None if progress is None else progress.show)
            if progress is not None:
                progress.show(evaluated=True, done=finished)
            yield step

    def fit_online(
        self,
        env: Any,
        n_steps: int,
        dataset: Dataset,
        buffer_size: Optional[int] = None,
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        log_dir: "Optional[str | os.PathLike[str]]" = None,
        callback: Optional[Callable[[int], Any]] = None,
    ) -> dict:
        """Online from the first update (`dac train --finetune-at 0`): one
        step of `env` before each of `n_steps` updates, batches from a ring
        buffer that starts with `dataset` and takes the online steps;
        evaluations in copies of `env`. Returns the history as `fit`."""
        return self.fit(
            dataset, n_steps, eval_every, eval_episodes, None, log_dir, callback,
            eval_env=env, finetune_at=0, buffer_size=buffer_size,
        )

    def history(self) -> dict:
        """The run folder's metrics.csv and eval.csv rows, as lists of dicts."""
        d = self.run_dir
        if d is None:
            return {"metrics": [], "eval": [], "online": []}
        out = {"metrics": _dac.read_csv(d / "metrics.csv"), "eval": _dac.read_csv(d / "eval.csv"), "online": []}
        if (d / "online.csv").exists():
            out["online"] = _dac.read_csv(d / "online.csv")
        return out

    def save(self, path: "str | os.PathLike[str]") -> None:
        """Writes a run folder (config.toml, checkpoints/step-N.safetensors
        and .json, latest) that `DAC.load` and `dac train --resume` read."""
        self._inner.save(Path(path))

    def predict(self, observations: Any, deterministic: bool = True, seed: Optional[int] = None) -> np.ndarray:
        """Actions (B, act_dim) for states (B, obs_dim) by DAC's acting
        rule: N_a candidates from the diffusion policy, the one with the
        highest mean Q of the target critics; clipped to [-1, 1].

        Deterministic by default: each state's candidates are drawn from a
        generator seeded by `seed` (default 0) and the state itself, so a
        state gets the same action in every call, batch, thread count and
        reload of the model. `deterministic=False` is the rule as the
        evaluation runs it, drawing from the model's own generator (or one
        seeded `seed`), so repeated calls differ."""
        rows = _float_rows("observations", _as_batch(observations), 2)
        return self._inner.predict(rows, bool(deterministic), None if seed is None else int(seed))

    def sample(self, observations: Any, n: int = 1) -> np.ndarray:
        """`n` raw diffusion samples per state: (B, n, act_dim)."""
        return self._inner.sample(_float_rows("observations", _as_batch(observations), 2), int(n))

    def predict_value(self, observations: Any, actions: Any) -> dict:
        """The target ensemble's Q of (state, action) rows: {"mean", "std",
        "lcb"} (each (B,); lcb = mean - rho * std, rho the run's)."""
        mean, std, lcb = self._inner.predict_value(
            _float_rows("observations", _as_batch(observations), 2),
            _float_rows("actions", _as_batch(actions), 2),
        )
        return {"mean": mean, "std": std, "lcb": lcb}

    def evaluate(
        self,
        env: Any = None,
        n_episodes: Optional[int] = None,
        seed: Optional[int] = None,
        max_episode_steps: Optional[int] = None,
    ) -> dict:
        """Evaluation episodes, as the run evaluates: in lockstep, one
        batched policy call per step, episode i reset with the seed
        `dac.eval_seeds(seed, step, n)[i]` and acting with its own
        generator (`episode_policy`). Without `env`, in dac's simulator of
        the run's task (`dac eval`: `seed` is the run's); with `env` (a
        Gymnasium env, a factory, or a list of envs), in copies of it.
        Returns mean/std/min/max return, the episodes and, for tasks with
        D4RL or Minari references, the normalised score. Episodes in `env`
        end at `max_episode_steps` (default: the environment's time limit,
        else DEFAULT_MAX_EPISODE_STEPS, 1000); Ctrl-C raises
        KeyboardInterrupt."""
        if env is None:
            if seed is not None:
                raise ValueError("seed: dac's own evaluation uses the run's seed (pass env= to choose one)")
            if max_episode_steps is not None:
                raise ValueError("max_episode_steps: dac's own simulator keeps the task's time limit (pass env= to choose one)")
            return json.loads(self._inner.evaluate_native(n_episodes))["eval"]
        n = 10 if n_episodes is None else int(n_episodes)
        if n < 1:
            raise ValueError("n_episodes must be at least 1")
        seeds = _dac.eval_seeds(self._run_seed() if seed is None else int(seed), self.step, n)
        adapters = _env_factory(env, max_episode_steps)(n)
        return json.loads(self._inner.evaluate_envs(adapters, seeds))

    def record(
        self,
        path: "Optional[str | os.PathLike[str]]" = None,
        n_episodes: int = 1,
        seed: Optional[int] = None,
        format: Optional[str] = None,
        size: "tuple[int, int]" = (480, 480),
        fps: int = 50,
        caption: bool = True,
        shadows: bool = True,
        force: bool = False,
    ) -> dict:
        """`dac record`: a GIF (or, with format="mp4" or a `.mp4` path, an
        mp4 through ffmpeg) of the run folder's newest checkpoint acting in
        dac's simulator of the run's task, offscreen: the run's own
        evaluation episodes at that step (or those seeded `seed`, `seed +
        1`, ...), Gymnasium's camera, the step, return and success written
        on each frame. `path` defaults to
        `run_dir/videos/step-STEP.gif`. Returns what was recorded (per
        episode: seed, return, length, success, frames), as the JSON file
        written beside the video. A file already at `path` is replaced
        only when it is an earlier recording and `force` is true."""
        d = self.run_dir
        if d is None:
            raise ValueError("record films a run folder's checkpoint: fit, load or save first")
        w, h = (int(v) for v in size)
        return json.loads(_dac.record(
            d, None if path is None else Path(path), int(n_episodes), None if seed is None else int(seed),
            format, w, h, int(fps), bool(caption), bool(shadows), self._inner.threads, bool(force),
        ))

    def episode_policy(self, seed: int) -> "_dac.EpisodePolicy":
        """The acting rule with the generator of the evaluation episode
        seeded `seed`: `.act(obs)` per step (clipped to [-1, 1]) acts as
        `evaluate` acts in that episode."""
        return self._inner.episode_policy(int(seed))

    def _run_seed(self) -> int:
        return self._inner.run_seed

    @property
    def step(self) -> int:
        """Updates done (the newest checkpoint's step)."""
        return self._inner.step

    @property
    def run_dir(self) -> Optional[Path]:
        """The run folder, once the model has one."""
        d = self._inner.run_dir
        return None if d is None else Path(d)

    @property
    def config(self) -> dict:
        """The learner's settings (config.toml's [dac])."""
        return json.loads(self._inner.config_json())


def _call_back(callback: Callable[..., Any], model: "DAC", step: int) -> None:
    """`callback(model, step, metrics)`, or `callback(step)` when it takes
    one argument."""
    import inspect

    try:
        params = inspect.signature(callback).parameters.values()
        positional = [p for p in params if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        varargs = any(p.kind == p.VAR_POSITIONAL for p in params)
    except (TypeError, ValueError):
        positional, varargs = [None, None, None], False
    if len(positional) == 1 and not varargs:
        callback(step)
        return
    if len(positional) < 3 and not varargs:
        raise TypeError("callback: a function of (model, step, metrics) or of (step) expected")
    run = model.run_dir
    metrics: dict = {}
    for name in ("metrics.csv", "eval.csv"):
        row = _Progress._last_row(run / name) if run is not None else None
        if row:
            metrics.update({("eval_" + k if name == "eval.csv" and k != "step" else k): v for k, v in row.items()})
    callback(model, step, metrics)


_LOCOMOTION_IDS = {"Hopper": "hopper", "Walker2d": "walker2d", "HalfCheetah": "halfcheetah"}


def start_like_dac(env: Any) -> Any:
    """`env`, Gymnasium's Hopper, Walker2d or HalfCheetah (v4 or v5),
    wrapped so that `reset(seed=k)` starts where dac's own simulator starts
    episode k: dac draws its reset noise from its own generator, so an
    unwrapped env starts elsewhere for the same seed (the same task law,
    other episodes). `model.evaluate(lambda: start_like_dac(gym.make(
    "Hopper-v4")))` then runs the episodes `model.evaluate()` runs."""
    import gymnasium as gym

    spec_id = getattr(getattr(env, "spec", None), "id", None) or ""
    name, _, version = spec_id.partition("-")
    task = _LOCOMOTION_IDS.get(name)
    if task is None or version not in ("v4", "v5"):
        raise ValueError(
            f"start_like_dac: {spec_id or 'an env without a spec'} is not one of dac's locomotion "
            "tasks (Hopper, Walker2d, HalfCheetah; v4 or v5)"
        )

    class StartLikeDac(gym.Wrapper):
        def reset(self, *, seed: Optional[int] = None, options: Any = None):
            if seed is None:
                raise ValueError("start_like_dac: reset needs a seed (dac's starts are per seed)")
            super().reset(seed=seed, options=options)
            qpos, qvel = _dac.reset_state(task, version, int(seed))
            self.unwrapped.set_state(np.array(qpos), np.array(qvel))
            return self.unwrapped._get_obs(), {}

    return StartLikeDac(env)


class _Progress:
    """The progress line of a `fit`: the step, updates/s, the time left and
    the latest metrics.csv and eval.csv rows of the run folder, on stderr.
    In a terminal or a notebook it is rewritten in place (every half
    second of training); in a log (a pipe or a file) it is one line per
    evaluation."""

    def __init__(self, run: Path, total: int, start: int = 0) -> None:
        import sys
        import time

        self.run, self.total, self.start, self.time = run, total, start, time
        self.out = sys.stderr
        isatty = getattr(self.out, "isatty", None)
        self.live = bool(isatty and isatty()) or "ipykernel" in sys.modules
        self.t0 = time.monotonic()

    @staticmethod
    def _last_row(path: Path) -> Optional[dict]:
        try:
            with open(path, "rb") as f:
                head = f.readline().decode().strip().split(",")
                f.seek(0, os.SEEK_END)
                f.seek(max(0, f.tell() - 4096))
                lines = f.read().decode(errors="replace").strip().split("\n")
        except OSError:
            return None
        last = lines[-1].split(",") if lines else []
        if len(last) != len(head) or last == head:
            return None
        try:
            return {k: float(v) for k, v in zip(head, last) if v != ""}
        except ValueError:
            return None

    def line(self) -> str:
        m = self._last_row(self.run / "metrics.csv")
        e = self._last_row(self.run / "eval.csv")
        step = int(m["step"]) if m else 0
        elapsed = self.time.monotonic() - self.t0
        done = step - self.start
        rate = done / elapsed if elapsed > 0 and done > 0 else 0.0
        left = (self.total - step) / rate if rate > 0 else float("nan")
        parts = [f"step {step:,}/{self.total:,}", f"{rate:.1f} updates/s"]
        if left == left:
            parts.append(f"{int(left) // 60}:{int(left) % 60:02d} left")
        if m:
            parts.append(f"critic loss {m.get('critic_loss', float('nan')):.4g}, Q {m.get('q_mean', float('nan')):.4g}")
        if e:
            score = e.get("normalized_score", e.get("success_percent"))
            if score is not None:
                parts.append(f"score {score:.1f} at {int(e['step']):,}")
        return "dac fit: " + " | ".join(parts)

    def show(self, evaluated: bool = False, done: bool = False) -> None:
        if self.live:
            end = "\n" if done else ""
            print("\r" + self.line().ljust(100), end=end, file=self.out, flush=True)
        elif evaluated:
            print(self.line(), file=self.out, flush=True)


def _as_batch(x: Any) -> np.ndarray:
    a = np.asarray(x)
    return a[None, :] if a.ndim == 1 else a

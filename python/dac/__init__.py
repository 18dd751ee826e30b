"""dac: Diffusion Actor-Critic (ICLR 2025) for offline RL, fast on CPUs.

The Rust core of the `dac` command from Python: train on D4RL/Minari files
or your own arrays, act, evaluate, and read or write the run folders
`dac train` writes (the same files, the same numbers).

    import dac
    data = dac.Dataset.from_file("hopper-medium-replay-v2.hdf5")
    model = dac.DAC(seed=0, hidden=64)
    history = model.fit(data, n_steps=2000, eval_every=500, log_dir="runs/py")
    actions = model.predict(observations)          # (B, act_dim), in [-1, 1]

The algorithm and the protocol are those of docs/ALGORITHM.md in the
repository; `fit` is `dac train` (section 7), `predict` its acting rule
(section 5).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from . import _dac
from ._dac import DacError

__all__ = ["DAC", "Dataset", "DacError"]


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
    if arr.dtype.kind == "f" and not np.all(np.isin(arr, (0.0, 1.0))):
        raise ValueError(f"{name}: flags must be 0 or 1")
    return np.ascontiguousarray(arr.astype(bool))


class Dataset:
    """An offline dataset, as `dac train` reads it."""

    def __init__(self, inner: "_dac.Dataset") -> None:
        self._inner = inner

    @staticmethod
    def from_file(path: "str | os.PathLike[str]", env: Optional[str] = None) -> "Dataset":
        """A D4RL HDF5 file or a Minari dataset folder (the task, preset and
        environment come from its metadata or name; `env` names the task
        where neither says it)."""
        return Dataset(_dac.Dataset.from_file(Path(path), env))

    @staticmethod
    def from_arrays(
        observations: Any,
        actions: Any,
        rewards: Any,
        next_observations: Any,
        terminals: Any,
        timeouts: Any = None,
        env: Optional[str] = None,
        name: Optional[str] = None,
        folder: "Optional[str | os.PathLike[str]]" = None,
    ) -> "Dataset":
        """Transitions as arrays: observations and next_observations (N,
        obs_dim), actions (N, act_dim), rewards (N,), terminals and timeouts
        (N,) flags (timeouts: the episode was cut after this step; default
        none). Each row's next state is its own next_observations row.

        The arrays are written to `folder/<name>.hdf5` (a D4RL-layout file;
        default: a new folder under the system's temporary directory), the
        file `fit` trains on; `name` is how dac recognises the task and
        preset, as for any file (default: `<env>-arrays`)."""
        obs = _float_rows("observations", observations, 2)
        act = _float_rows("actions", actions, 2)
        rew = _float_rows("rewards", rewards, 1)
        nxt = _float_rows("next_observations", next_observations, 2)
        n = obs.shape[0]
        term = _flags("terminals", terminals, n)
        tout = np.zeros(n, bool) if timeouts is None else _flags("timeouts", timeouts, n)
        name = name or (f"{env}-arrays" if env else "arrays")
        inner = _dac.Dataset.from_arrays(
            obs, act, rew, nxt, term, tout, env, name, None if folder is None else Path(folder)
        )
        return Dataset(inner)

    def info(self) -> dict:
        """What `dac dataset info --json` prints, as a dict."""
        return json.loads(self._inner.info_json())

    @property
    def path(self) -> Path:
        """The file `fit` trains on."""
        return Path(self._inner.path)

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

    `preset` is one of docs/ALGORITHM.md section 7's (`hopper-medium-replay`,
    ...; default: the dataset's, else the spec's defaults), `settings` any
    `DacConfig` key (`hidden=64`, `rho=1.5`, ...): unknown keys and bad
    values raise ValueError naming the key."""

    def __init__(
        self,
        preset: Optional[str] = None,
        seed: int = 0,
        threads: Optional[int] = None,
        **settings: Any,
    ) -> None:
        self._inner = _dac.Learner(preset, seed, threads, settings)

    @staticmethod
    def load(path: "str | os.PathLike[str]") -> "DAC":
        """Any `dac train` run folder (or one `save` wrote): its settings
        and newest checkpoint."""
        m = DAC.__new__(DAC)
        m._inner = _dac.Learner.load(Path(path))
        return m

    def fit(
        self,
        dataset: Dataset,
        n_steps: int,
        eval_every: Optional[int] = None,
        eval_episodes: int = 10,
        log_every: int = 1000,
        log_dir: "Optional[str | os.PathLike[str]]" = None,
        callback: Optional[Callable[[int], Any]] = None,
    ) -> dict:
        """`dac train` on `dataset` for `n_steps` updates, evaluating (and
        checkpointing) every `eval_every` steps (default: n_steps // 10) in
        the dataset's environment, into `log_dir` (default: a new folder
        under the system's temporary directory): the CLI's run folder, byte
        for byte. `callback(step)` runs after each evaluation. Returns the
        history: {"metrics": metrics.csv rows, "eval": eval.csv rows}.
        Ctrl-C stops the run at its next step and raises KeyboardInterrupt;
        every checkpoint on disk is whole."""
        if not isinstance(dataset, Dataset):
            raise ValueError("dataset: a dac.Dataset expected (Dataset.from_file / from_arrays)")
        if eval_every is None:
            eval_every = max(1, n_steps // 10)
        if log_dir is None:
            import tempfile

            log_dir = tempfile.mkdtemp(prefix="dac-fit-")
        out = Path(log_dir)
        self._inner.fit(
            dataset._inner, int(n_steps), out, int(eval_every), int(eval_episodes), int(log_every), callback
        )
        return self.history()

    def history(self) -> dict:
        """The run folder's metrics.csv and eval.csv rows, as lists of dicts."""
        d = self.run_dir
        if d is None:
            return {"metrics": [], "eval": []}
        return {
            "metrics": _dac.read_csv(d / "metrics.csv"),
            "eval": _dac.read_csv(d / "eval.csv"),
        }

    def save(self, path: "str | os.PathLike[str]") -> None:
        """Writes a run folder (config.toml, checkpoints/step-N.safetensors
        and .json, latest) that `DAC.load` and `dac train --resume` read."""
        self._inner.save(Path(path))

    def predict(self, observations: Any) -> np.ndarray:
        """Actions (B, act_dim) for states (B, obs_dim) by the acting rule:
        N_a candidates from the diffusion policy, the argmax of the target
        critics' mean Q; clipped to [-1, 1]."""
        return self._inner.predict(_float_rows("observations", _as_batch(observations), 2))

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

    def evaluate(self, n_episodes: Optional[int] = None) -> dict:
        """`dac eval`: episodes in the run's own environment (dac's native
        simulator), seeded as the run's evaluation at this step; the
        report as a dict (mean/std return, normalised score)."""
        return json.loads(self._inner.evaluate_native(n_episodes))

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


def _as_batch(x: Any) -> np.ndarray:
    a = np.asarray(x)
    return a[None, :] if a.ndim == 1 else a

"""Type stubs of the Rust extension `dac._dac` (python/src/lib.rs); the
public API is `dac.DAC` and `dac.Dataset` in dac/__init__.py."""

from os import PathLike
from typing import Any, Callable, Optional, final

import numpy as np
import numpy.typing as npt

MAX_EPISODE_STEPS: int
DEFAULT_MAX_EPISODE_STEPS: int

__version__: str

__all__ = [
    "DacError",
    "__version__",
    "MAX_EPISODE_STEPS",
    "DEFAULT_MAX_EPISODE_STEPS",
    "Dataset",
    "Learner",
    "read_csv",
    "eval_seeds",
    "reset_state",
    "record",
    "EpisodePolicy",
]

class DacError(Exception):
    """An error of dac's Rust core, with the CLI's one-line message."""

@final
class Dataset:
    """A dataset file on disk (arrays are written to one)."""

    @staticmethod
    def from_file(path: PathLike[str], env: Optional[str] = None) -> Dataset: ...
    @staticmethod
    def from_arrays(
        observations: npt.NDArray[np.float32],
        actions: npt.NDArray[np.float32],
        rewards: npt.NDArray[np.float32],
        next_observations: Optional[npt.NDArray[np.float32]],
        terminals: npt.NDArray[np.bool_],
        timeouts: npt.NDArray[np.bool_],
        env: Optional[str],
        name: str,
        folder: Optional[PathLike[str]],
    ) -> Dataset: ...
    def with_flavour(self, flavour: str) -> Dataset: ...
    def info_json(self) -> str: ...
    @property
    def path(self) -> str: ...
    @property
    def env(self) -> Optional[str]: ...
    @property
    def flavour(self) -> Optional[str]: ...
    @property
    def obs_dim(self) -> int: ...
    @property
    def act_dim(self) -> int: ...
    def __len__(self) -> int: ...

@final
class Learner:
    """The learner behind `dac.DAC`."""

    def __new__(
        cls,
        preset: Optional[str] = None,
        seed: int = 0,
        threads: Optional[int] = None,
        settings: Optional[dict[str, Any]] = None,
    ) -> Learner: ...
    def fit_begin(
        self,
        dataset: Dataset,
        n_steps: int,
        out: PathLike[str],
        eval_every: Optional[int] = None,
        eval_episodes: Optional[int] = None,
        log_every: Optional[int] = None,
        finetune_at: Optional[int] = None,
        buffer_size: Optional[int] = None,
        envs: Optional[Callable[[int], list[Any]]] = None,
        reward_shaping: Optional[str] = None,
        tensorboard: bool = True,
    ) -> None: ...
    def adopt_model_settings(self) -> None: ...
    def fit_continue(
        self, dataset: Dataset, n_steps: int, envs: Optional[Callable[[int], list[Any]]] = None
    ) -> int: ...
    def fit_next(self, on_wait: Optional[Callable[[], Any]] = None) -> tuple[int, bool]: ...
    @staticmethod
    def load(dir: PathLike[str], threads: Optional[int] = None) -> Learner: ...
    def save(self, dir: PathLike[str]) -> None: ...
    def predict(
        self, obs: npt.NDArray[np.float32], deterministic: bool = True, seed: Optional[int] = None
    ) -> npt.NDArray[np.float32]: ...
    def sample(self, obs: npt.NDArray[np.float32], n: int) -> npt.NDArray[np.float32]: ...
    def predict_value(
        self, obs: npt.NDArray[np.float32], actions: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]: ...
    def evaluate_native(self, n_episodes: Optional[int] = None) -> str: ...
    def evaluate_envs(self, adapters: list[Any], seeds: list[int]) -> str: ...
    def episode_policy(self, seed: int) -> EpisodePolicy: ...
    @property
    def threads(self) -> Optional[int]: ...
    @property
    def run_seed(self) -> int: ...
    @property
    def step(self) -> int: ...
    @property
    def run_dir(self) -> Optional[str]: ...
    def config_json(self) -> str: ...

@final
class EpisodePolicy:
    """One evaluation episode's policy: the acting rule with that episode's generator."""

    def act(self, obs: list[float]) -> list[float]: ...

def read_csv(path: PathLike[str]) -> list[dict[str, float | str]]: ...
def eval_seeds(seed: int, step: int, n: int) -> list[int]: ...
def reset_state(task: str, version: str, seed: int) -> tuple[list[float], list[float]]: ...
def record(
    run_dir: PathLike[str],
    out: Optional[PathLike[str]] = None,
    episodes: int = 1,
    seed: Optional[int] = None,
    format: Optional[str] = None,
    width: int = 480,
    height: int = 480,
    fps: int = 50,
    caption: bool = True,
    shadows: bool = True,
    threads: Optional[int] = None,
    force: bool = False,
) -> str: ...

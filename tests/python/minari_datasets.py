"""Writes small Minari datasets with Minari 0.5.4's own DataCollector, for
tests/it/minari_meta.rs.

Usage: minari_datasets.py ROOT

Every dataset is recorded with uniformly random actions (seeded) in HDF5
format under ROOT (MINARI_DATASETS_PATH), so its folder is
ROOT/<dataset_id>/data/{main_data.hdf5,metadata.json}:

- test/antmaze-umaze-random-v0: AntMaze_UMaze-v4 as registered (a name
  that says no maze to dac's path rules), 2 episodes of 700 steps;

(in the antmaze ones every other episode starts in its goal's cell, through
gymnasium-robotics' reset options, so that returns differ)
- D4RL/antmaze/medium-play-v1: AntMaze_Medium-v4 cut at 150 steps, with an
  eval_env_spec whose map has one start cell (1, 1) and one goal cell
  (6, 6) and ref_min_score 0 / ref_max_score 80;
- test/antmaze-own-map-v0: AntMaze_UMaze-v4 on a 5 x 7 map of its own with
  start, goal and combined cells, episodic (continuing_task False) with
  reset_target, 120 steps;
- mujoco/hopper/random-v0: Hopper-v5; mujoco/walker2d/random-v0:
  Walker2d-v5 (30 episodes each).

Prints the dataset folders, one per line.
"""

import os
import sys
import warnings

warnings.filterwarnings("ignore")


def main():
    root = sys.argv[1]
    os.environ["MINARI_DATASETS_PATH"] = root
    import gymnasium as gym
    import gymnasium_robotics
    import minari
    from minari import DataCollector

    gym.register_envs(gymnasium_robotics)

    def record(dataset_id, env, episodes, seed, near_goal=None, **create):
        """near_goal: a cell where every other episode starts with its goal
        (gymnasium-robotics' reset options), so some episodes succeed."""
        env = DataCollector(env, data_format="hdf5")
        env.action_space.seed(seed)
        for e in range(episodes):
            options = None
            if near_goal is not None and e % 2 == 0:
                options = {"goal_cell": near_goal, "reset_cell": near_goal}
            env.reset(seed=seed + e, options=options)
            while True:
                _, _, term, trunc, _ = env.step(env.action_space.sample())
                if term or trunc:
                    break
        env.create_dataset(dataset_id=dataset_id, algorithm_name="random",
                           author="dac tests", author_email="none",
                           code_permalink="tests/python/minari_datasets.py",
                           description="random actions", **create)
        env.close()
        print(os.path.join(root, dataset_id))

    record("test/antmaze-umaze-random-v0", gym.make("AntMaze_UMaze-v4"), 2, 0,
           near_goal=[3, 1])

    eval_map = [
        [1, 1, 1, 1, 1, 1, 1, 1],
        [1, "r", 0, 1, 1, 0, 0, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 1, 0, 0, 0, 1, 1, 1],
        [1, 0, 0, 1, 0, 0, 0, 1],
        [1, 0, 1, 0, 0, 1, 0, 1],
        [1, 0, 0, 0, 1, 0, "g", 1],
        [1, 1, 1, 1, 1, 1, 1, 1],
    ]
    eval_env = gym.make("AntMaze_Medium-v4", maze_map=eval_map, continuing_task=True,
                        reset_target=False, max_episode_steps=1000)
    record("D4RL/antmaze/medium-play-v1",
           gym.make("AntMaze_Medium-v4", max_episode_steps=150), 3, 10, near_goal=[1, 1],
           eval_env=eval_env.spec, ref_min_score=0.0, ref_max_score=80.0)

    own_map = [
        [1, 1, 1, 1, 1, 1, 1],
        [1, "r", 0, 1, "c", 0, 1],
        [1, 0, 0, 1, 0, 1, 1],
        [1, 0, 0, 0, 0, "g", 1],
        [1, 1, 1, 1, 1, 1, 1],
    ]
    record("test/antmaze-own-map-v0",
           gym.make("AntMaze_UMaze-v4", maze_map=own_map, continuing_task=False,
                    reset_target=True, max_episode_steps=120), 3, 20, near_goal=[3, 5])

    record("mujoco/hopper/random-v0", gym.make("Hopper-v5"), 30, 30)
    record("mujoco/walker2d/random-v0", gym.make("Walker2d-v5"), 30, 40)
    _ = minari


if __name__ == "__main__":
    main()

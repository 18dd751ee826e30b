"""Writes two small Minari datasets of the appendix's tasks with Minari
0.5.4's own DataCollector, for tests/it/pen_kitchen_train.rs.

Usage: minari_hand_datasets.py ROOT

Both are recorded with seeded uniformly random actions in HDF5 format under
ROOT (MINARI_DATASETS_PATH), so each folder is
ROOT/<dataset_id>/data/{main_data.hdf5,metadata.json}:

- D4RL/pen/human-v2: AdroitHandPen-v1 cut at 40 steps, 3 episodes, with
  ref_min_score / ref_max_score as Minari's pen datasets carry them;
- D4RL/kitchen/mixed-v2: FrankaKitchen-v1 with the mixed tasks (microwave,
  kettle, bottom burner, light switch), tasks not removed and no
  termination on completion as Minari's recordings, cut at 30 steps, 2
  episodes; its observations are Dicts (achieved_goal and desired_goal
  per task, observation), stored as nested groups.

FrankaKitchen-v1 needs its joint helpers patched under mujoco 3.17 and
numpy 2 (hand_reference.patch_joint_helpers). Prints the dataset folders,
one per line.
"""

import os
import sys
import warnings

warnings.filterwarnings("ignore")

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def main():
    root = sys.argv[1]
    os.environ["MINARI_DATASETS_PATH"] = root
    import gymnasium as gym
    import gymnasium_robotics
    from minari import DataCollector

    from hand_reference import patch_joint_helpers

    gym.register_envs(gymnasium_robotics)
    patch_joint_helpers()

    def record(dataset_id, env, episodes, seed, **create):
        env = DataCollector(env, data_format="hdf5")
        env.action_space.seed(seed)
        for e in range(episodes):
            env.reset(seed=seed + e)
            while True:
                _, _, term, trunc, _ = env.step(env.action_space.sample())
                if term or trunc:
                    break
        env.create_dataset(dataset_id=dataset_id, algorithm_name="random",
                           author="dac tests", author_email="none",
                           code_permalink="tests/python/minari_hand_datasets.py",
                           **create)
        print(os.path.join(root, dataset_id))

    record("D4RL/pen/human-v2",
           gym.make("AdroitHandPen-v1", max_episode_steps=40), 3, 11,
           ref_min_score=96.262799, ref_max_score=3076.8331017826877)
    tasks = ["microwave", "kettle", "bottom burner", "light switch"]
    record("D4RL/kitchen/mixed-v2",
           gym.make("FrankaKitchen-v1", tasks_to_complete=tasks,
                    remove_task_when_completed=False,
                    terminate_on_tasks_completed=False, max_episode_steps=30),
           2, 12)


if __name__ == "__main__":
    main()

"""scripts/label_rates.py: the rewarded fraction of shared data under source and relabel labels."""

import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest
from minigrid.core.constants import COLOR_TO_IDX

from otshare.experiments.presets import get_preset
from otshare.train.checkpoint import read_buffers
from otshare.train.loop import train
from otshare.train.run_dir import RunPaths

pytestmark = pytest.mark.slow  # each test trains a run of its own

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("label_rates", ROOT / "scripts" / "label_rates.py")
label_rates = importlib.util.module_from_spec(spec)
spec.loader.exec_module(label_rates)


@pytest.mark.parametrize("n_step", [1, 3])
def test_label_rates_of_a_relabel_run(n_step, tmp_path):
    # two multi-colour rooms with the same goals and different targets, sharing with relabel
    tasks = ("OTShare/MultiColorRoom-v0:n_goals=2,target_color=red",
             "OTShare/MultiColorRoom-v0:n_goals=2,target_color=green")
    tiny = get_preset("tiny")
    config = dataclasses.replace(tiny, tasks=tasks, sharing="full", share_reward="relabel",
                                 total_steps=800, sac=dataclasses.replace(tiny.sac, n_step=n_step))
    train(config, tmp_path / "run", progress=False)
    rates = label_rates.label_rates(tmp_path / "run")
    assert rates.shape == (2, 2, 2)
    # a task's own data relabelled by its own reward function is rewarded exactly as stored
    # (n-step rows: step by step, from each summed step's record)
    np.testing.assert_array_equal(rates[0, 0, 0], rates[0, 0, 1])
    np.testing.assert_array_equal(rates[1, 1, 0], rates[1, 1, 1])
    assert rates[0, 0, 0] > 0 or rates[1, 1, 0] > 0  # random walks in a 7x7 room reach goals
    # across tasks, from the stored records by hand (agent_pos 2, step_count, goal_color,
    # moved; one record per summed step): the red receiver is rewarded on a row where the green
    # task's agent moved onto red within the row's steps
    buffers = read_buffers(RunPaths(tmp_path / "run").checkpoint)
    size = int(buffers.size)
    info = buffers.data.info[1, :size].reshape(size, n_step, 5)
    summed = np.arange(n_step) < buffers.data.steps[1, :size, None]
    onto_red = ((info[..., 3] == COLOR_TO_IDX["red"]) & (info[..., 4] != 0) & summed).any(-1)
    assert rates[0, 1, 1] == np.mean(onto_red)
    assert rates[0, 1, 0] == np.mean(buffers.data.reward[1, :size] > 0)


def test_label_rates_refuses_a_run_without_relabel_records(tmp_path, otshare):
    train(dataclasses.replace(get_preset("tiny"), total_steps=200), tmp_path / "run",
          progress=False)
    proc = otshare.python(ROOT / "scripts" / "label_rates.py", tmp_path / "run")
    assert proc.returncode == 1 and "give a relabel run" in proc.stderr
    assert "Traceback" not in proc.stderr

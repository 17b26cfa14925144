"""The built-in suites of `otshare compare --suite`: their tasks and declared groups."""

import pytest

from otshare.config import TrainConfig, parse_task
from otshare.experiments.suites import SUITES, get_suite


def test_families_groups_are_the_two_families():
    # tasks 0, 1: green-goal corner rooms (7x7, 8x8); tasks 2, 3: red-target colour rooms
    suite = get_suite("families")
    assert TrainConfig(tasks=suite.tasks, groups=suite.groups).group_ids == (0, 0, 1, 1)
    specs = [parse_task(t) for t in suite.tasks]
    for group in ((0, 1), (2, 3)):
        # within a family one task, up to the room's size
        assert len({specs[i].env_id for i in group}) == 1
        assert len({tuple(kv for kv in specs[i].kwargs if kv[0] != "size")
                     for i in group}) == 1
        assert len({dict(specs[i].kwargs).get("size") for i in group}) == 2
    assert specs[0].env_id != specs[2].env_id  # across families the tasks differ


@pytest.mark.parametrize("name", sorted(SUITES))
def test_every_suite_declares_valid_groups(name):
    suite = get_suite(name)
    ids = TrainConfig(tasks=suite.tasks, groups=suite.groups).group_ids
    assert len(ids) == len(suite.tasks)
    assert suite.train_config().total_steps == suite.steps_per_task * len(suite.tasks)


def test_the_stock_minigrid_suites_train_with_minigrid_al_in_whole_rounds():
    from otshare.agents.settings import LEARNER_SETTINGS

    for name in ("mt3", "mt5"):
        suite = get_suite(name)
        config = suite.train_config()
        assert suite.learner == "minigrid-al"
        assert config.algo == "dqn" and config.dqn == LEARNER_SETTINGS["minigrid-al"].hp
        assert config.dqn.advantage_learning == 0.9
        assert config.agent_steps == 200_000 and config.eval_every == 10_000
        # a derived budget that is not whole rounds of 8 envs is rounded down, not refused
        small = suite.train_config(25_000, eval_points=10)
        assert small.eval_every == 2_496 and small.agent_steps == 25_000


@pytest.mark.parametrize("name", ["rooms", "families", "conflict", "swap", "sizes"])
def test_the_own_room_suites_learn_with_sac_stable(name):
    import dataclasses

    from otshare.agents.config import SACConfig

    config = get_suite(name).train_config()
    assert get_suite(name).learner == "sac-stable"
    # Table 4.5 but for the two stability changes (docs/results/stability-2026-12-18)
    assert config.algo == "sac" and not config.sac.entropy_backup
    assert config.sac.n_step == 3
    assert dataclasses.replace(config.sac, entropy_backup=True, n_step=1) == SACConfig()


def test_the_beyond_experiment_keeps_its_own_suites_on_thesis():
    from otshare.agents.config import SACConfig
    from otshare.experiments.beyond import suite_config

    for name in ("families", "conflict"):  # as run on 12-15, before sac-stable
        assert suite_config(name).sac == SACConfig()


def test_the_beyond_experiment_keeps_mt3_as_its_plan_fixed_it():
    from otshare.experiments.beyond import suite_config

    config = suite_config("mt3")
    assert config.algo == "sac" and config.sac.n_step == 5  # minigrid-nstep, as run on 12-15
    assert config.agent_steps == 40_000


def test_quick_sizes_of_a_several_env_learner_are_whole_rounds():
    import dataclasses

    from otshare.experiments.comparison import quick_config

    base = dataclasses.replace(get_suite("mt3").train_config(), eval_every=2_000, total_steps=3 * 60_000)
    config, seeds = quick_config(base, 5)
    assert seeds == 2
    assert config.agent_steps == 12_000 and config.eval_every == 1_200  # 12k per task, 10 points
    assert config.agent_steps % 8 == 0 and config.eval_every % 8 == 0
    odd, _ = quick_config(dataclasses.replace(base, total_steps=3 * 50_000), 3)
    assert (odd.agent_steps, odd.eval_every) == (10_000, 1_000)
    odd, _ = quick_config(dataclasses.replace(base, total_steps=3 * 52_000), 3)
    assert (odd.agent_steps, odd.eval_every) == (10_400, 1_040)
    odd, _ = quick_config(dataclasses.replace(base, total_steps=3 * 51_000), 3)
    assert (odd.agent_steps, odd.eval_every) == (10_200 // 8 * 8, 1_016)


def test_the_held_out_swap_suite_shares_observations_across_families_and_not_rewards():
    suite = get_suite("swap")
    assert TrainConfig(tasks=suite.tasks, groups=suite.groups).group_ids == (0, 0, 1, 1)
    specs = [dict(parse_task(t).kwargs) for t in suite.tasks]
    colours = [s["target_color"] for s in specs]
    sizes = [s["size"] for s in specs]
    assert colours[0] == colours[1] != colours[2] == colours[3]  # a family: one target
    assert sizes[:2] == sizes[2:] and sizes[0] != sizes[1]  # across: the same rooms
    assert {s["n_goals"] for s in specs} == {2}  # both colours are in every room
    design = {t for name in ("families", "conflict", "rooms") for t in get_suite(name).tasks}
    assert not design & (set(suite.tasks) | set(get_suite("sizes").tasks))


def test_the_held_out_sizes_suite_is_one_task_at_three_sizes_in_one_group():
    suite = get_suite("sizes")
    assert TrainConfig(tasks=suite.tasks, groups=suite.groups).group_ids == (0, 0, 0)
    specs = [parse_task(t) for t in suite.tasks]
    assert len({s.env_id for s in specs}) == 1
    assert len({dict(s.kwargs)["size"] for s in specs}) == 3


def test_relabel_on_the_conflict_suite_keeps_its_n_step_targets():
    import dataclasses

    config = get_suite("conflict").train_config()  # checked on construction
    assert config.sac.n_step > 1
    dataclasses.replace(config, share_reward="relabel")  # checked again: accepted


def test_the_second_held_out_suites_hold_no_task_of_the_six_before_them():
    earlier = {t for name in ("families", "conflict", "rooms", "swap", "sizes", "traps")
               for t in get_suite(name).tasks}
    for name in ("corners", "unequal"):
        assert not earlier & set(get_suite(name).tasks), name


def test_the_corners_suite_is_one_room_with_its_goal_in_three_corners():
    specs = [parse_task(t) for t in get_suite("corners").tasks]
    assert len({s.env_id for s in specs}) == 3  # the corner is in the id
    assert {dict(s.kwargs)["size"] for s in specs} == {9}
    assert get_suite("corners").groups == ()


def test_the_unequal_suite_has_three_families_of_sizes_two_one_one_among_trap_rooms():
    suite = get_suite("unequal")
    assert TrainConfig(tasks=suite.tasks, groups=suite.groups).group_ids == (0, 0, 1, 2)
    specs = [dict(parse_task(t).kwargs) for t in suite.tasks]
    assert [s["target_color"] for s in specs] == ["red", "red", "green", "blue"]
    assert all(s["n_goals"] == 3 and s["wrong_goal_ends"] for s in specs)

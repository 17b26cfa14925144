"""TrainConfig: task groups, the options of the new rules and labels."""

import pytest

from otshare.config import TrainConfig, parse_groups

TASKS = ("A-v0", "B-v0", "C-v0:x=1", "D-v0")


def test_groups_by_index_and_by_label_and_the_rest_alone():
    assert parse_groups(("0+1", "C-v0:x=1+3"), TASKS) == (0, 0, 1, 1)
    assert parse_groups(("1+3",), TASKS) == (1, 0, 2, 0)
    assert parse_groups((), TASKS) == (0, 1, 2, 3)


@pytest.mark.parametrize("groups, match", [
    (("0+9",), "tasks 0..3 only"),
    (("0+4",), "names task 4, but the run has tasks 0..3 only"),  # one past the last index
    (("0+E-v0",), "'E-v0', which is not in --tasks"),
    (("0+1", "1+2"), "in two groups"),
    (("+",), "is empty"),
])
def test_bad_groups(groups, match):
    with pytest.raises(ValueError, match=match):
        parse_groups(groups, TASKS)


def test_a_repeated_task_must_be_named_by_index():
    with pytest.raises(ValueError, match="name it by its index"):
        parse_groups(("A-v0",), ("A-v0", "A-v0"))
    assert parse_groups(("0", "1"), ("A-v0", "A-v0")) == (0, 1)


def test_oracle_needs_groups_and_labels_are_checked():
    with pytest.raises(ValueError, match="oracle rule needs declared groups"):
        TrainConfig(sharing="oracle")
    assert TrainConfig(sharing="oracle", groups=("0+1",)).group_ids == (0, 0)
    with pytest.raises(ValueError, match="share_reward must be one of"):
        TrainConfig(share_reward="half")
    with pytest.raises(ValueError, match="not in --tasks"):
        TrainConfig(groups=("0+OTShare/Nope-v0",))



def test_the_last_index_is_a_task():
    assert parse_groups(("0+3",), TASKS) == (0, 1, 2, 0)

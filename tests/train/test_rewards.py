"""GRPO rewards on hand-made completions: exact format, set-IoU and path values (SoM and NLP)."""

from __future__ import annotations

import numpy as np
import pytest

from unograsp.train import rewards

THINK_12 = "<think>Object 2 is occluded by object 1. Object 1 is not occluded.</think>\n"

# (completion, top_objects, expected r_fmt, expected r_task); target is object 2.
SOM_CASES = [
    (THINK_12 + "<answer>[1]</answer>", [1], 1.0, 1.0),  # correct and well formed
    (THINK_12 + "<answer>[1, 3]</answer>", [1], 1.0, 0.5),  # one extra id: 1/2
    (THINK_12 + "<answer>[3]</answer>", [1], 1.0, 0.0),  # wrong id
    (THINK_12 + "<answer>[3, 1]</answer>", [1, 3], 1.0, 1.0),  # order does not matter
    (THINK_12 + "<answer>[1, 2, 3]</answer>", [1, 3], 1.0, 2 / 3),  # 2 shared of 3 in the union
    (THINK_12 + "<answer>[]</answer>", [1], 1.0, 0.0),  # empty answer
    ("<answer>[1]</answer>", [1], 0.0, 1.0),  # no think: right answer, bad format
    (THINK_12 + "<answer>[1]", [1], 0.0, 0.0),  # unclosed answer: nothing parsed
    ("<think>a</think><answer>[1]</answer>", [1], 1.0, 1.0),  # no newline needed between blocks
    (THINK_12 + "<answer>[1]</answer><answer>[3]</answer>", [1], 0.0, 1.0),  # two answers: bad format, first read
    ("hello", [1], 0.0, 0.0),  # not a trace at all
    ("", [1], 0.0, 0.0),  # empty generation
]


@pytest.mark.parametrize("text,tops,r_fmt,r_task", SOM_CASES)
@pytest.mark.parametrize("conversational", [False, True])  # TRL passes strings or message lists
def test_som_rewards(text, tops, r_fmt, r_task, conversational):
    completion = [{"role": "assistant", "content": text}] if conversational else text
    cols = {"setting": ["som"], "query_object": [2], "top_objects": [tops]}
    assert rewards.format_reward([completion], **cols) == [r_fmt]
    assert rewards.task_reward([completion], **cols) == [r_task]
    assert rewards.combined_reward([completion], **cols) == [r_fmt + r_task]
    assert rewards.combined_reward([completion], weights={"format": 0.5, "task": 2.0}, **cols) == [
        0.5 * r_fmt + 2.0 * r_task]


def _instance_map(tmp_path):
    imap = np.zeros((84, 112), np.int32)
    imap[10:40, 10:50] = 1  # red box, centre (30, 25)
    imap[30:70, 40:90] = 2  # blue can, centre (65, 50)
    imap[5:25, 90:110] = 3  # green bowl, centre (100, 15)
    path = tmp_path / "image_000001.npy"
    np.save(path, imap)
    return str(path)


NLP_THINK = "<think>blue can at (65, 50) is occluded by red box at (30, 25).</think>\n"

# (answer points, point_scale, top_objects, expected r_task); target is object 2.
NLP_CASES = [
    ("<points 30 25>red box</points>", [1.0, 1.0], [1], 1.0),  # the red box's label point
    ("<points 0 0>red box</points>", [1.0, 1.0], [1], 0.0),  # background: a miss, dropped
    ("<points 30 25>red box</points>, <points 100 15>green bowl</points>", [1.0, 1.0], [1], 0.5),  # one extra
    ("<points 100 15>bowl</points>, <points 30 25>box</points>", [1.0, 1.0], [1, 3], 1.0),  # both tops
    ("<points 8 6>red box</points>", [2.0, 2.0], [1], 1.0),  # resized frame: (8, 6) * 2 -> (16, 12), the box
    ("<points 8 6>red box</points>", [1.0, 1.0], [1], 0.0),  # the same point unscaled lands on background
]


@pytest.mark.parametrize("points,scale,tops,r_task", NLP_CASES)
def test_nlp_rewards(tmp_path, points, scale, tops, r_task):
    text = NLP_THINK + f"<answer>[{points}]</answer>"
    cols = {"setting": ["nlp"], "query_object": [2], "top_objects": [tops],
            "annotation": [_instance_map(tmp_path)], "point_scale": [scale]}
    assert rewards.format_reward([text], **cols) == [1.0]
    assert rewards.task_reward([text], **cols) == [r_task]


# (completion, gt paths, expected 1 - MP_NED); target is object 2.
PATH_CASES = [
    (THINK_12 + "<answer>[1]</answer>", [[1, 2]], 1.0),  # exact path
    ("<answer>[1]</answer>", [[1, 2]], 0.5),  # no think: official reads [[2]], NED 1/2
    (THINK_12 + "<answer>[1]</answer>", [[1, 2], [3, 2]], 0.5),  # one of two paths: (0 + 1) / 2
]


@pytest.mark.parametrize("text,gt_paths,expected", PATH_CASES)
def test_path_reward(text, gt_paths, expected):
    cols = {"setting": ["som"], "query_object": [2], "occlusion_paths": [gt_paths]}
    assert rewards.path_reward([text], **cols) == [expected]


def test_batch_and_extra_trl_kwargs():
    # TRL adds prompts, completion_ids, trainer_state, log_* ...: they must be ignored.
    texts = [THINK_12 + "<answer>[1]</answer>", "junk"]
    cols = {"setting": ["som"] * 2, "query_object": [2, 2], "top_objects": [[1], [1]],
            "prompts": [None, None], "completion_ids": [[1], [2]], "trainer_state": object()}
    assert rewards.task_reward(texts, **cols) == [1.0, 0.0]
    assert rewards.make_task_reward("strict")(texts, **cols) == [1.0, 0.0]
    assert rewards.make_task_reward("official").__name__ == "task_reward"

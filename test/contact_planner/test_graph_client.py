"""The graph client's own rules, without a graph."""

from types import SimpleNamespace

import numpy as np

from contact_planner.graph_client import distinct_parts, part_prompts, parts_of, same_contacts


def test_same_contacts_in_any_order_within_the_tolerance():
    a = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    assert same_contacts(a, a[[2, 0, 1]] + 0.002, 0.005)
    assert not same_contacts(a, a + np.array([0.006, 0.0, 0.0]), 0.005)
    assert not same_contacts(a, a[:2], 0.005)  # as many contacts, or not the same
    # Each contact has its own partner: two contacts near one of the other set's are not that set.
    b = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.0, 0.05, 0.0]])
    assert not same_contacts(a, b, 0.005)


def cloud(label: str, xyz=(0.0, 0.0, 0.0), size=(0.1, 0.1, 0.1)):
    x, y, z = xyz
    return SimpleNamespace(label=label, pose=SimpleNamespace(position=SimpleNamespace(x=x, y=y, z=z)),
                           size=SimpleNamespace(x=size[0], y=size[1], z=size[2]))


def test_part_prompts_ask_for_doors_drawers_and_their_handles_of_every_object_but_the_table():
    prompts = part_prompts(["microwave", "table", "milk_box", "microwave door"], ("door", "drawer"))
    assert prompts == {"microwave door": "", "the handle of the microwave door": "microwave door",
                       "microwave drawer": "", "the handle of the microwave drawer": "microwave drawer",
                       "milk box door": "", "the handle of the milk box door": "milk box door",
                       "milk box drawer": "", "the handle of the milk box drawer": "milk box drawer"}


def test_distinct_parts_drop_a_part_that_is_an_object_and_a_handle_without_its_door():
    prompts = part_prompts(["microwave", "bread", "cup"], ("door", "drawer"))
    objects = [cloud("the handle of the microwave door", (0.1, 0.2, 0.9), (0.02, 0.02, 0.2)),
               cloud("microwave", (0.2, 0.4, 0.9), (0.5, 0.4, 0.3)), cloud("bread", (0.0, 0.0, 0.8)),
               cloud("microwave door", (0.0, 0.4, 0.9), (0.4, 0.05, 0.3)),
               cloud("bread drawer", (0.0, 0.0, 0.805)),  # the bread again
               cloud("the handle of the cup door", (0.3, 0.0, 0.8), (0.02, 0.05, 0.06)), cloud("cup", (0.3, 0.0, 0.8))]
    kept = [o.label for o in distinct_parts(objects, prompts)]
    assert kept == ["microwave", "bread", "cup", "microwave door", "the handle of the microwave door"]


def test_the_parts_that_move_with_an_object_are_those_named_after_it():
    labels = ["microwave", "microwave door", "the handle of the microwave door", "fridge door", "cup"]
    objects = SimpleNamespace(objects=[SimpleNamespace(id=f"o{i}", label=label) for i, label in enumerate(labels)])
    door, microwave, cup = objects.objects[1], objects.objects[0], objects.objects[4]
    assert [o.label for o in parts_of(objects, door)] == ["the handle of the microwave door"]
    assert [o.label for o in parts_of(objects, microwave)] == ["microwave door", "the handle of the microwave door"]
    assert parts_of(objects, cup) == []

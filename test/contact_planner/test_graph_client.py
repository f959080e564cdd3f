"""The graph client's own rules, without a graph."""

from types import SimpleNamespace

from contact_planner.graph_client import contact_set, distinct_parts, part_prompts, parts_of


def proposal(indices=(), points=()):
    from geometry_msgs.msg import Point

    return SimpleNamespace(contact_indices=list(indices), contact_points=[Point(x=x, y=y, z=z) for x, y, z in points])


def test_a_contact_set_is_its_cloud_indices_in_any_order_or_else_its_points():
    assert contact_set(proposal([4, 1, 9])) == contact_set(proposal([9, 4, 1]))
    assert contact_set(proposal([4, 1, 9])) != contact_set(proposal([4, 1, 8]))
    a = [(0.0, 0.0, 0.0), (0.05, 0.0, 0.0)]
    assert contact_set(proposal(points=a)) == contact_set(proposal(points=a[::-1]))
    assert contact_set(proposal(points=a)) != contact_set(proposal(points=[(0.0, 0.0, 0.002), (0.05, 0.0, 0.0)]))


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

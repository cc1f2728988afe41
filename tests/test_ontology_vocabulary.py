"""Other logs' vocabularies: object classes the TBox does not define are read by their head
noun, and the everyday object classes are aligned to their SOMA classes directly."""

from __future__ import annotations

import pytest
from rdflib.namespace import RDFS

from ontology import loader


@pytest.mark.parametrize(
    ("name", "head"),
    [
        ("DrinkingMug", "Mug"),
        ("MilkBottle", "Bottle"),
        ("KitchenCounter", "Counter"),
        ("PancakeBatter", "Batter"),
        ("Cup", "Cup"),
        ("HandTowel", None),  # only suffixes count: a towel is not a hand
        ("TableCloth", None),
        ("Floor", None),
    ],
)
def test_head_class(name, head):
    assert loader.head_class(name) == head


def test_is_a_uses_the_head_noun():
    assert loader.is_a("DrinkingMug", "Container") and loader.is_a("RightHand", "BodyPart")
    assert loader.is_a("SomethingUnknown", "SomethingUnknown")
    assert not loader.is_a("HandTowel", "BodyPart") and not loader.is_a(None, "Hand")


def test_everyday_objects_aligned_to_soma_directly():
    g = loader.tbox_graph()
    for name in ("Cup", "Bottle", "Bowl", "Plate", "Table", "Spatula", "Knife", "Spoon", "Hand"):
        assert (loader.FE[name], RDFS.subClassOf, loader.SOMA[name]) in g, name
    assert (loader.FE.Tool, RDFS.subClassOf, loader.SOMA.DesignedTool) in g
    assert (loader.FE.Container, RDFS.subClassOf, loader.SOMA.DesignedContainer) in g

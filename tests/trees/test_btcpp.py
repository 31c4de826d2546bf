"""Every shipped tree loads in BehaviorTree.CPP v4 itself, through the PyPI bindings.

``behaviortreepy`` (BT.CPP 4 compiled, with pybind11) registers nodes only
as simple actions, conditions and decorators, without ports and without a
way to register a custom control node. Checked on 0.1.4, the newest on PyPI,
and its source (``src/behavior_tree_wrapper.cpp``): the factory binds only
``register_simple_action`` / ``_condition`` / ``_decorator`` /
``_stateful_action`` and the tree registrations, not ``registerNodeType``,
``registerBuilder`` nor ``registerFromPlugin``; ``ControlNode`` is bound with
no constructor and no trampoline (a Python subclass raises "No constructor
defined!"); and a ``<Control ID="Scoped"/>`` in the file's ``TreeNodesModel``
does not make a builder (BT.CPP answers "Node not recognized: Scoped"; the
model only describes nodes to Groot2). So, for each shipped file:

* its embedded ``<TreeNodesModel>`` is read and every Action / Condition /
  Decorator of it registered under its ID;
* BT.CPP's parser and ``VerifyXML`` then check the file (and its includes),
  except that a custom control of the model (``Scoped``) stands as BT.CPP's
  ``Sequence``: VerifyXML's rule for every control node is the same
  (at least one child), and the bindings cannot register another;
* the attributes of the model's nodes are left out of the copy BT.CPP
  builds (the port-less registrations would refuse them), and this test
  checks BT.CPP's own rule for them instead: every attribute is a port the
  model declares;
* BT.CPP then creates the main tree, which checks the built-ins' ports
  (``RetryUntilSuccessful num_attempts``, …), SubTree remapping and includes.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import behaviortreepy as btcpp
import pytest

from trees.builder import TREES_DIR, list_trees
from trees.groot import model_is_current


def _status(*_args: object) -> btcpp.NodeStatus:
    return btcpp.NodeStatus.SUCCESS


def _model(path: Path) -> ET.Element:
    model = ET.parse(path).getroot().find("TreeNodesModel")
    assert model is not None, f"{path.name} has no TreeNodesModel"
    return model


def _factory(model: ET.Element) -> tuple[btcpp.BehaviorTreeFactory, set[str]]:
    """A factory with every Action, Condition and Decorator of the model; the Control IDs."""
    factory = btcpp.BehaviorTreeFactory()
    controls: set[str] = set()
    for node in model:
        node_id = node.get("ID", "")
        if node.tag == "Action":
            factory.register_simple_action(node_id, _status)
        elif node.tag == "Condition":
            factory.register_simple_condition(node_id, _status)
        elif node.tag == "Decorator":
            factory.register_simple_decorator(node_id, _status)
        elif node.tag == "Control":
            controls.add(node_id)
    return factory, controls


def _ports(model: ET.Element) -> dict[str, set[str]]:
    return {
        n.get("ID", ""): {p.get("name", "") for p in n if p.tag.endswith("_port")} for n in model
    }


def _btcpp_copy(src: Path, dst: Path, model: ET.Element, controls: set[str]) -> None:
    """``src`` as the bindings can build it: model nodes without attributes, controls as
    Sequence (see the module docstring)."""
    root = ET.parse(src).getroot()
    ids = _ports(model)
    for bt in root.findall("BehaviorTree"):
        for el in bt.iter():
            if el.tag in ids:
                name = el.get("name")
                el.attrib.clear()
                if name:
                    el.set("name", name)
                if el.tag in controls:
                    el.tag = "Sequence"
    dst.write_bytes(ET.tostring(root, xml_declaration=True, encoding="UTF-8"))


@pytest.mark.parametrize("name", list_trees())
def test_every_shipped_tree_loads_in_behaviortree_cpp(name, tmp_path):
    for p in TREES_DIR.glob("*.xml"):  # the copies include each other
        model = _model(p)
        _btcpp_copy(p, tmp_path / p.name, model, _factory(model)[1])
    path = TREES_DIR / f"{name}.xml"
    assert model_is_current(path), f"run python -m trees.groot to refresh {path.name}"
    factory, controls = _factory(_model(path))
    assert controls == {"Scoped"}
    # BT.CPP's parser, VerifyXML and createTree: includes, SubTree remapping, built-ins' ports
    tree = factory.create_tree_from_file(str(tmp_path / path.name))
    assert tree.root_node() is not None


@pytest.mark.parametrize("name", list_trees())
def test_every_attribute_of_a_model_node_is_a_port_of_the_model(name):
    path = TREES_DIR / f"{name}.xml"
    ports = _ports(_model(path))
    for bt in ET.parse(path).getroot().findall("BehaviorTree"):
        for el in bt.iter():
            if el.tag in ports:
                assert set(el.attrib) - {"name"} <= ports[el.tag], (name, el.tag, el.attrib)


def test_behaviortree_cpp_rejects_py_trees_retry(tmp_path):
    """The check can fail: py_trees' ``Retry num_failures`` is no BT.CPP node."""
    factory = btcpp.BehaviorTreeFactory()
    factory.register_simple_action("Touch", _status)
    old = (
        '<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T">'
        '<Retry num_failures="3"><Touch/></Retry></BehaviorTree></root>'
    )
    with pytest.raises(RuntimeError, match="Node not recognized: Retry"):
        factory.register_behavior_tree_from_text(old)
    new = old.replace("<Retry num_failures", "<RetryUntilSuccessful num_attempts").replace(
        "</Retry>", "</RetryUntilSuccessful>"
    )
    factory.register_behavior_tree_from_text(new)
    factory.create_tree("T")
    bad = new.replace('num_attempts="3"', 'num_attempts="abc"')
    factory = btcpp.BehaviorTreeFactory()
    factory.register_simple_action("Touch", _status)
    factory.register_behavior_tree_from_text(bad)
    with pytest.raises(RuntimeError, match="can not be converted to int"):
        factory.create_tree("T")


def test_the_bindings_still_cannot_build_a_custom_control_node():
    """Why ``Scoped`` stands as ``Sequence`` above; when a release can build it, this fails
    and the stand-in goes."""
    xml = (
        '<root BTCPP_format="4" main_tree_to_execute="T"><BehaviorTree ID="T">'
        "<Scoped><Touch/><Touch/></Scoped></BehaviorTree>"
        '<TreeNodesModel><Control ID="Scoped"/><Action ID="Touch"/></TreeNodesModel></root>'
    )
    factory = btcpp.BehaviorTreeFactory()
    factory.register_simple_action("Touch", _status)
    assert not any("control" in name for name in dir(factory))  # no register_*_control
    with pytest.raises(TypeError, match="No constructor defined"):
        type("Scoped", (btcpp.ControlNode,), {})()
    with pytest.raises(RuntimeError, match="Node not recognized: Scoped"):
        factory.register_behavior_tree_from_text(xml)
        factory.create_tree("T")

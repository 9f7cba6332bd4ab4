"""Files are read only through safe loaders: YAML through Drake's typed loader (a schema,
no arbitrary objects), policies through `torch.load(..., weights_only=True)`, logs through
`np.load(..., allow_pickle=False)`; nothing unpickles."""

import re
from pathlib import Path

import dart_drake

PACKAGE = Path(dart_drake.__file__).parent
UNSAFE = [
    (re.compile(r"^\s*(import|from)\s+(yaml|ruamel)\b", re.MULTILINE),
     "YAML goes through pydrake.common.yaml.yaml_load_typed only"),
    (re.compile(r"\byaml\.(load|unsafe_load|full_load|load_all)\s*\("), "PyYAML loader"),
    (re.compile(r"^\s*(import|from)\s+(c?pickle|cloudpickle|dill|shelve|marshal)\b", re.MULTILINE),
     "pickle-based deserialization"),
    (re.compile(r"\bpickle\.loads?\s*\("), "pickle.load"),
    (re.compile(r"allow_pickle\s*=\s*True"), "np.load with allow_pickle=True"),
]


def _sources():
    files = sorted(PACKAGE.rglob("*.py"))
    assert len(files) > 20
    return [(f, f.read_text()) for f in files]


def _calls(text, name):
    """The argument text of each call `name(...)` (balanced parentheses)."""
    for m in re.finditer(re.escape(name) + r"\s*\(", text):
        depth, i = 1, m.end()
        while depth and i < len(text):
            depth += {"(": 1, ")": -1}.get(text[i], 0)
            i += 1
        yield text[m.end():i - 1]


def test_no_unsafe_deserialization_in_the_package():
    found = [f"{f.relative_to(PACKAGE)}: {why}" for f, text in _sources()
             for pattern, why in UNSAFE if pattern.search(text)]
    assert not found, found


def test_torch_and_numpy_loads_are_weights_only_and_pickle_free():
    torch_loads, np_loads = 0, 0
    for f, text in _sources():
        for args in _calls(text, "torch.load"):
            torch_loads += 1
            assert re.search(r"weights_only\s*=\s*True", args), f"{f}: torch.load({args})"
        for args in _calls(text, "np.load"):
            np_loads += 1
            assert re.search(r"allow_pickle\s*=\s*False", args), f"{f}: np.load({args})"
    assert torch_loads >= 1 and np_loads >= 1  # The checks saw the real loaders.


def test_scenarios_load_only_through_drake_typed_yaml():
    # Drake's untyped yaml_load is the SafeLoader that yaml_load_typed itself parses with
    # (plain dicts, lists and scalars): scenario.py uses it only to see which keys a layer
    # names (unknown keys and bad types named with their block, the shape-size rule);
    # every value still comes from yaml_load_typed.
    from dart_drake import scenario
    text = Path(scenario.__file__).read_text()
    assert "yaml_load_typed(schema=Scenario" in text
    for f, t in _sources():
        for m in re.finditer(r"\byaml_load\w*", t):
            allowed = ("yaml_load_typed", "yaml_load") if f.name == "scenario.py" else (
                "yaml_load_typed",)
            assert m.group(0) in allowed, f"{f}: {m.group(0)}"
    assert "from pydrake.common.yaml import" in text

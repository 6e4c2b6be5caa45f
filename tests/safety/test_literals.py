"""The literal parser (sb3_davnav.safety.literals): rl-zoo's policy_kwargs strings read as
plain data without eval, and anything else refused before it runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch as th
import yaml

from sb3_davnav.common.errors import InputError
from sb3_davnav.formats.zoo import parse_zoo_value, resolve_policy_kwargs

REPO = Path(__file__).resolve().parents[2]


def _policy_kwargs_strings() -> list[str]:
    """Every policy_kwargs string of the shipped zoo files and the ablation files."""
    found = set()
    for path in [*(REPO / "zoo_configs").glob("*.yml"), *(REPO / "docs" / "ablations").glob("*.yml")]:
        for entry in (yaml.safe_load(path.read_text()) or {}).values():
            if isinstance(entry, dict) and isinstance(entry.get("policy_kwargs"), str):
                found.add(entry["policy_kwargs"])
    return sorted(found)


def test_every_shipped_policy_kwargs_string_is_read_without_eval_as_eval_would():
    strings = _policy_kwargs_strings()
    assert len(strings) >= 5
    for text in strings:
        assert parse_zoo_value(text, "test") == eval(text, {})  # the shipped, literal strings
    # The forms with classes rl-zoo's users write: kept as dotted names, resolved on use.
    text = (
        "dict(net_arch=[64, dict(pi=[64], vf=[-1, 1e-3])], activation_fn=nn.ReLU, optimizer_class=th.optim.Adam, "
        "features_extractor_class=importlib.import_module('sb3_davnav.policies').DAVNavExtractor, "
        "features_extractor_kwargs=dict(activation_fn=th.nn.Tanh))"
    )
    parsed = parse_zoo_value(text, "test")
    assert parsed["activation_fn"] == "torch.nn.ReLU" and parsed["optimizer_class"] == "torch.optim.Adam"
    assert parsed["features_extractor_class"] == "sb3_davnav.policies.DAVNavExtractor"
    assert json.loads(json.dumps(parsed)) == parsed
    from sb3_davnav.policies import DAVNavExtractor

    resolved = resolve_policy_kwargs(parsed, "test")
    assert resolved["activation_fn"] is th.nn.ReLU and resolved["optimizer_class"] is th.optim.Adam
    assert resolved["features_extractor_class"] is DAVNavExtractor
    assert resolved["features_extractor_kwargs"]["activation_fn"] is th.nn.Tanh


@pytest.mark.parametrize("text", [
    "__import__('os').system('touch {marker}')",
    "dict(a=open('{marker}', 'w'))",
    "dict(activation_fn=importlib.import_module('os').system)",
    "dict(activation_fn=sys.modules)",
    "[0] * 10 ** 10",
    "dict(activation_fn=sb3_davnav.__main__.X)",
])
def test_a_policy_kwargs_string_that_is_not_plain_data_is_refused_and_runs_nothing(tmp_path, text):
    marker = tmp_path / "ran"
    with pytest.raises(InputError, match=r"not a literal, dict.*--trust-model-file"):
        parse_zoo_value(text.format(marker=marker), "config x.yml")
    assert not marker.exists()

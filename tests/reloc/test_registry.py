"""reloc/registry.py: one registry of methods; checkpoints find model classes through it."""

import pytest
from torch import nn

from reloc.registry import METHODS, get_method, model_class, register_method, unregister_method


class _Model(nn.Module):
    kind = "toy-reg"


class _Method:
    name = "toy-reg"
    model_class = _Model


def test_register_find_and_remove():
    register_method(_Method)
    try:
        assert get_method("toy-reg") is _Method and model_class("toy-reg") is _Model
        register_method(_Method)  # the same class again: fine

        class Other:
            name = "toy-reg"
            model_class = _Model

        with pytest.raises(ValueError, match="already registered"):
            register_method(Other)
        register_method(replace=True)(Other)
        assert get_method("toy-reg") is Other
    finally:
        unregister_method("toy-reg")
    assert "toy-reg" not in METHODS
    with pytest.raises(ValueError, match="unknown uncertainty method 'toy-reg'"):
        get_method("toy-reg")
    with pytest.raises(KeyError):
        model_class("toy-reg")


def test_registration_checks_the_class():
    class NoName:
        model_class = None

    with pytest.raises(ValueError, match="needs a non-empty class attribute `name`"):
        register_method(NoName)

    class WrongKind:
        name = "toy-x"
        model_class = _Model

    with pytest.raises(ValueError, match=r"model_class.kind must be 'toy-x'"):
        register_method(WrongKind)
    assert "toy-x" not in METHODS

"""Generation methods behind one interface (``base.Method``); ``METHODS`` names them.

    authoring   the exact fill of the authoring paper (the default)
    similarity  music-similarity retrieval (Lee, Lee & Park 2012)
    random      a random walk through the motion graph (the baseline)
    features    perceptual music/motion feature matching (J. W. Kim 2009)
    two-level   the two-level transformer choreographer (Cheng & Wang 2024; needs PyTorch)
"""
from __future__ import annotations

from .authoring import Authoring
from .base import Method, MethodError, Parameter, Request
from .features import FeatureMatching
from .random_walk import RandomWalk
from .similarity import Similarity
from .two_level.method import TwoLevel

METHODS: dict[str, type[Method]] = {m.name: m for m in (Authoring, Similarity, RandomWalk, FeatureMatching,
                                                        TwoLevel)}
DEFAULT_METHOD = "authoring"


def method_class(name: str) -> type[Method]:
    try:
        return METHODS[name]
    except KeyError:
        raise MethodError(f"no generation method '{name}'; there are {', '.join(METHODS)}") from None


def make_method(name: str, params: dict | None = None) -> Method:
    """The method ``name`` with ``params`` (others at their defaults); MethodError when it cannot run here."""
    cls = method_class(name)
    reason = cls.unavailable()
    if reason:
        raise MethodError(f"method {name} is unavailable: {reason}")
    return cls(**(params or {}))


def describe_methods() -> list[dict]:
    """Every method with its parameters and defaults, and why it is unavailable (or null)."""
    return [{"name": m.name, "title": m.title, "summary": m.summary, "unavailable": m.unavailable(),
             "parameters": [p.to_json() for p in m.PARAMETERS]} for m in METHODS.values()]


def parse_params(name: str, items: list[str]) -> dict:
    """``["KEY=VALUE", ...]`` -> checked parameters of method ``name``."""
    cls = method_class(name)
    known = {p.name: p for p in cls.PARAMETERS}
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise MethodError(f"--param {item}: expected KEY=VALUE")
        if key not in known:
            raise MethodError(f"method {name}: unknown parameter {key!r}; it has {', '.join(known) or 'none'}")
        out[key] = known[key].check(value.strip(), name)
    return out


__all__ = ["METHODS", "DEFAULT_METHOD", "Method", "MethodError", "Parameter", "Request", "make_method",
           "method_class", "describe_methods", "parse_params"]

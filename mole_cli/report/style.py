"""Colours, labels and orders shared by every figure of `mole plot` (paper Fig. 5-11).

One method keeps one colour in every figure, so a reader who has learnt "MOLe is blue" on the
returns bars finds it blue again on the cumulative-reward curves and the training losses.
"""

from __future__ import annotations

from typing import Iterable

#: Methods in the order the paper's bar charts show them (meta-learned first, then baselines).
METHOD_ORDER: tuple[str, ...] = ("mole", "kshot", "continued", "mbrl", "mbrl-online")

#: Method -> colour (Okabe-Ito palette: distinguishable with the common colour-vision deficiencies).
METHOD_COLOURS: dict[str, str] = {
    "mole": "#0072B2",  # blue
    "kshot": "#E69F00",  # orange
    "continued": "#009E73",  # green
    "mbrl": "#D55E00",  # vermillion
    "mbrl-online": "#CC79A7",  # purple-pink
}
FALLBACK_COLOURS: tuple[str, ...] = ("#56B4E9", "#F0E442", "#999999", "#000000", "#8C564B")

#: Method -> the name a reader knows it by (paper Sec. 6 wording).
METHOD_LABELS: dict[str, str] = {
    "mole": "MOLe",
    "kshot": "k-shot adapt",
    "continued": "continued adapt",
    "mbrl": "MBRL",
    "mbrl-online": "MBRL + online",
}

#: Mixture components: saturated, distinct colours, cycled when a trial makes more than 10.
COMPONENT_COLOURS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)

#: True tasks: light tints, so task shading never reads as a component.
TASK_COLOURS: tuple[str, ...] = (
    "#dceefb", "#fde2c8", "#d8f0d2", "#f7d4d4", "#e6dcf3", "#efe2d6", "#f9dcef", "#e8e8e8",
)

SAVE_DPI = 150  # dots per inch of written PNGs


def ordered_methods(methods: Iterable[str]) -> list[str]:
    """The distinct `methods`, known ones in `METHOD_ORDER`, unknown ones after them by name."""
    present = set(methods)
    known = [m for m in METHOD_ORDER if m in present]
    return known + sorted(present - set(METHOD_ORDER))


def method_colour(method: str) -> str:
    """The method's colour; an unknown method gets a fallback colour fixed by its name."""
    if method in METHOD_COLOURS:
        return METHOD_COLOURS[method]
    # A stable, run-independent pick (str hash is salted per process, so sum the bytes instead).
    return FALLBACK_COLOURS[sum(method.encode()) % len(FALLBACK_COLOURS)]


def method_label(method: str) -> str:
    return METHOD_LABELS.get(method, method)


def component_colour(i: int) -> str:
    return COMPONENT_COLOURS[i % len(COMPONENT_COLOURS)]


def task_colour(i: int) -> str:
    return TASK_COLOURS[i % len(TASK_COLOURS)]

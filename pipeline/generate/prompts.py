"""Prompts from per-category templates and a material vocabulary, chosen by seed.

A prompt names the object's body material, often the material of its parts, and a setting, e.g. "a brushed steel
microwave with black plastic buttons in a bright kitchen". `PromptChoice` keeps the words so that the built-in
generator can give each part the material the prompt says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MATERIALS: dict[str, dict[str, object]] = {
    # word: texture kind, base colours (RGB 0-1), specular strength, shininess
    "oak wood": {"texture": "wood", "colours": [(0.62, 0.43, 0.24), (0.55, 0.36, 0.2)], "spec": 0.15, "shine": 12},
    "walnut wood": {"texture": "wood", "colours": [(0.36, 0.23, 0.14), (0.3, 0.19, 0.12)], "spec": 0.2, "shine": 16},
    "pine wood": {"texture": "wood", "colours": [(0.82, 0.66, 0.44), (0.76, 0.6, 0.38)], "spec": 0.1, "shine": 10},
    "brushed steel": {"texture": "brushed", "colours": [(0.72, 0.73, 0.75)], "spec": 0.7, "shine": 40},
    "polished chrome": {"texture": "smooth", "colours": [(0.85, 0.86, 0.88)], "spec": 1.0, "shine": 120},
    "black metal": {"texture": "brushed", "colours": [(0.12, 0.12, 0.13)], "spec": 0.5, "shine": 30},
    "brass": {"texture": "brushed", "colours": [(0.78, 0.62, 0.3)], "spec": 0.8, "shine": 60},
    "white plastic": {"texture": "speckle", "colours": [(0.92, 0.92, 0.9)], "spec": 0.35, "shine": 25},
    "black plastic": {"texture": "speckle", "colours": [(0.08, 0.08, 0.09)], "spec": 0.35, "shine": 25},
    "red plastic": {"texture": "speckle", "colours": [(0.75, 0.12, 0.1)], "spec": 0.4, "shine": 30},
    "blue plastic": {"texture": "speckle", "colours": [(0.15, 0.3, 0.7)], "spec": 0.4, "shine": 30},
    "green plastic": {"texture": "speckle", "colours": [(0.2, 0.55, 0.3)], "spec": 0.4, "shine": 30},
    "matte grey plastic": {"texture": "speckle", "colours": [(0.5, 0.5, 0.52)], "spec": 0.1, "shine": 8},
    "tinted glass": {"texture": "glass", "colours": [(0.25, 0.35, 0.38)], "spec": 1.0, "shine": 150},
    "rubber": {"texture": "speckle", "colours": [(0.15, 0.15, 0.15)], "spec": 0.05, "shine": 4},
    "ceramic": {"texture": "smooth", "colours": [(0.95, 0.95, 0.93)], "spec": 0.6, "shine": 80},
    "painted metal": {"texture": "smooth", "colours": [(0.7, 0.2, 0.15), (0.2, 0.35, 0.6), (0.85, 0.82, 0.7)],
                      "spec": 0.45, "shine": 45},
}

SETTINGS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    # words: (top colour, bottom colour) of the background gradient
    "a bright kitchen": ((0.93, 0.91, 0.86), (0.7, 0.66, 0.6)),
    "a dim living room": ((0.35, 0.3, 0.26), (0.18, 0.15, 0.13)),
    "a white studio": ((0.98, 0.98, 0.98), (0.82, 0.82, 0.84)),
    "an office": ((0.78, 0.8, 0.82), (0.5, 0.52, 0.55)),
    "a workshop": ((0.55, 0.5, 0.42), (0.3, 0.27, 0.22)),
    "a bathroom": ((0.85, 0.9, 0.92), (0.6, 0.68, 0.7)),
    "a bedroom at night": ((0.2, 0.22, 0.32), (0.08, 0.08, 0.14)),
}

BODY_MATERIALS: dict[str, list[str]] = {
    "StorageFurniture": ["oak wood", "walnut wood", "pine wood", "white plastic", "painted metal"],
    "Table": ["oak wood", "walnut wood", "pine wood", "white plastic"],
    "Door": ["oak wood", "walnut wood", "pine wood", "painted metal", "white plastic"],
    "Box": ["pine wood", "oak wood", "red plastic", "blue plastic", "painted metal"],
    "Toilet": ["ceramic", "white plastic"],
    "Bucket": ["red plastic", "blue plastic", "green plastic", "brushed steel"],
    "KitchenPot": ["brushed steel", "polished chrome", "black metal", "painted metal"],
    "Safe": ["black metal", "painted metal", "brushed steel"],
}
DEFAULT_BODY = ["brushed steel", "white plastic", "black plastic", "matte grey plastic", "painted metal",
                "black metal", "red plastic", "blue plastic"]
PART_MATERIALS: dict[int, list[str]] = {
    1: ["brushed steel", "polished chrome", "black plastic", "brass"],   # line handle
    2: ["brushed steel", "brass", "black plastic", "polished chrome"],   # round handle
    3: ["black plastic", "white plastic", "rubber", "red plastic"],      # button
    4: [],                                                               # door: body material or glass
    5: [],                                                               # drawer: body material
    6: ["tinted glass", "brushed steel", "black plastic"],               # slider lid
    7: [],                                                               # hinge lid: body material
    8: ["black plastic", "brushed steel", "white plastic"],              # knob
    9: ["brushed steel", "black plastic", "black metal"],                # hinge handle
}
TEMPLATES = [
    "a {body} {noun} in {setting}",
    "a {body} {noun} with {part} {part_noun} in {setting}",
    "a photo of a {body} {noun} in {setting}",
    "a {noun} made of {body} with {part} {part_noun} in {setting}",
]
NOUNS = {"StorageFurniture": "cabinet", "WashingMachine": "washing machine", "CoffeeMachine": "coffee machine",
         "KitchenPot": "kitchen pot", "TrashCan": "trash can"}
PART_NOUNS = {1: "handles", 2: "knobs", 3: "buttons", 6: "lid", 8: "dials", 9: "handle"}


@dataclass(frozen=True)
class PromptChoice:
    """The prompt and the words it was made of: body material, material per part class, setting."""

    text: str
    body: str
    parts: dict[int, str]
    setting: str


def make_prompt(rng: np.random.Generator, category: str, part_classes: list[int]) -> PromptChoice:
    """A prompt for an object of `category` with parts of the given class ids, chosen by `rng`."""
    body = str(rng.choice(BODY_MATERIALS.get(category, DEFAULT_BODY)))
    setting = str(rng.choice(sorted(SETTINGS)))
    parts: dict[int, str] = {}
    for c in sorted(set(part_classes)):
        options = PART_MATERIALS.get(c, [])
        if c == 4 and rng.uniform() < 0.3:
            parts[c] = "tinted glass"
        elif options:
            parts[c] = str(rng.choice(options))
        else:
            parts[c] = body
    noun = NOUNS.get(category, category.lower())
    named = [c for c in sorted(parts) if c in PART_NOUNS and parts[c] != body]
    templates = TEMPLATES if named else TEMPLATES[:1] + TEMPLATES[2:3]
    template = str(rng.choice(templates))
    shown = named[int(rng.integers(len(named)))] if named else None
    text = template.format(body=body, noun=noun, setting=setting,
                           part=parts[shown] if shown else "", part_noun=PART_NOUNS.get(shown or 0, ""))
    return PromptChoice(text, body, parts, setting)


def view_prompt(rng: np.random.Generator, category: str, link_seg: np.ndarray, link_class: np.ndarray
                ) -> PromptChoice:
    """The prompt of one view: `make_prompt` over the part classes visible in `link_seg` (H,W) int16 (-1
    background, else a link index), `link_class` (L,) the GAPart class of each link (0 = not a part). Every backend
    calls this, so a seed gives the same prompt whichever backend draws the image."""
    present = np.unique(link_seg[link_seg >= 0])
    classes = [int(link_class[i]) for i in present if 0 <= i < len(link_class) and link_class[i] > 0]
    return make_prompt(rng, category, classes)

"""Class balance of the semantic losses (docs/conventions.md §10): the training views' class frequencies, the
cross-entropy weights made from them, and the classifier bias that starts a head at the (weighted) prior. Shared by
the 2D teacher and the 3D network."""

from __future__ import annotations

import numpy as np
import torch

from pipeline.perception.view_data import ViewReader


def class_prior(reader: ViewReader, views: np.ndarray, n_classes: int = 10, max_views: int = 64) -> np.ndarray:
    """(C,) frequencies of the semantic classes over the points of (at most `max_views`, evenly spaced) `views`,
    floored at 1e-4 and renormalised."""
    pick = views[np.linspace(0, len(views) - 1, min(len(views), max_views)).round().astype(int)]
    counts = sum(np.bincount(np.asarray(reader.arrays.sem[int(v)]).astype(np.int64), minlength=n_classes)
                 for v in pick.tolist())
    return floored_frequencies(np.asarray(counts, np.float64))


def floored_frequencies(counts: np.ndarray, floor: float = 1e-4) -> np.ndarray:
    """(C,) counts -> frequencies, each at least `floor`, summing to 1 (a class never seen still gets a finite
    weight and a finite log-prior)."""
    prior = np.maximum(counts / max(float(np.sum(counts)), 1.0), floor)
    return prior / prior.sum()


def class_weights(prior: np.ndarray, power: float) -> np.ndarray:
    """(C,) weights of the semantic cross-entropy: (1 / frequency)^power, normalised to a frequency-weighted mean
    of 1 (power 0: plain cross-entropy, the seed's)."""
    w = np.power(1.0 / prior, power)
    return w / float(np.sum(w * prior))


def weight_tensor(prior: np.ndarray, power: float, device: str | torch.device) -> torch.Tensor | None:
    """`class_weights` as a float32 tensor on `device`, or None for power 0 (plain cross-entropy)."""
    if power == 0:
        return None
    return torch.from_numpy(class_weights(prior, power)).to(torch.float32).to(device)


def start_from_prior(bias: torch.Tensor, frequencies: np.ndarray) -> None:
    """Set a classifier's bias (C,) to the log of `frequencies` (C,) (the training views' class frequencies times
    the class weights: the constant prediction that minimises the weighted loss), so the first steps are not spent
    learning how rare the parts are (the seed trains for 400 epochs; `quick` for a few)."""
    with torch.no_grad():
        bias.copy_(torch.from_numpy(np.log(frequencies / frequencies.sum())).to(bias.dtype))

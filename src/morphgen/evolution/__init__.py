"""The evolution loop: ``searcher`` (the optimiser, EvoTorch's strategy, as array state), ``trainer``
(Algorithm 1, one generation at a time) and ``training`` (one run start to finish: ``train``). The
optimiser's settings, which load no torch, are ``morphgen.optimizer``, beside the other settings."""

from morphgen.core import lazy

# name: the module of this package that defines it (loaded on first use, as the old module gave them)
_HOMES = {"Trainer": "trainer", "fingerprint": "trainer", "train": "training", "Summary": "training"}
__all__ = sorted(_HOMES)

__getattr__ = lazy.attributes(__name__, _HOMES)

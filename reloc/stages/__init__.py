"""Pipeline stages, each ``main(cfg) -> Path`` over a frozen, validated config, callable from Python and
from the thin CLIs in :mod:`reloc.commands`: ``train``, ``score``, ``evaluate``, ``evaluate_predictions``
(the benchmark and the ablation are :mod:`reloc.benchmark`)."""

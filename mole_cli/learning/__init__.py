"""Learning: the dynamics model and how it is trained, with no simulator and no CLI in sight.

``transitions`` (batches of (s, a, s')), ``functional`` (parameters as dicts, the one inner SGD
step), ``model`` (the MLP predicting normalised state changes), ``fit`` (supervised training of a
plain model), ``maml`` (meta-training, Finn et al.'s MAML, paper Eq. 1) with its low-rank
second-order fast path in ``maml_mlp``.
"""

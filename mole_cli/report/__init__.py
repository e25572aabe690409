"""Reading results back: summary statistics and the paper's figures.

``analysis`` (per-trial statistics), ``style`` (one figure style), ``plots`` (posteriors,
cumulative reward, returns, training curves), ``data_amount`` (the appendix figure: test
performance against meta-training data).
"""

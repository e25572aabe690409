"""Online adaptation during a trial: MOLe's mixture and the baselines it is compared with.

``crp`` (the Chinese restaurant process prior, paper Eq. 3), ``mixture`` (MOLe's EM over a
growing mixture of models, Algorithm 1, Eqs. 4-6), ``methods`` (the five online methods behind
one interface: mole, kshot, continued, mbrl, mbrl-online).
"""

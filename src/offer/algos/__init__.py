"""The training algorithms, one module each over the shared loop of Alg. 3 (``offer.core``).

Importing this package registers them (``offer.core.algorithm.register``); ``Config.algo``
selects one by name.
"""

from offer.algos.offer import OFFER
from offer.algos.pg import PG

__all__ = ["OFFER", "PG"]

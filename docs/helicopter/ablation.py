"""An ablation of ``helicopter-gust``: the wind drawn from p only, so OFFER learns the gust's
proposal alone. Run it with ``offer run docs/helicopter/ablation.py:uncontrolled_wind``."""

from dataclasses import replace

import offer
from offer.envvars import Product, Uncontrolled


def uncontrolled_wind() -> offer.Task:
    """helicopter-gust with ``Uncontrolled(wind)``: f = p for the wind, P(gust) learned."""
    task = offer.make("helicopter-gust")
    members = task.envvars.members
    return replace(
        task,
        name="helicopter-gust-uncontrolled-wind",
        envvars=Product(wind=Uncontrolled(members["wind"]), gust=members["gust"]),
        description=task.description + " [ablation: the wind is drawn from p only]",
    )

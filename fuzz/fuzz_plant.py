"""Fuzz target: the plant cores fed arbitrary commands.

``ReducedOrderPlant.advance`` and ``FullOrderPlant.advance`` take any float ``u``. Properties:

* a non-finite ``u`` raises :class:`~flutter_core.errors.NonFiniteInputError` and leaves the
  plant untouched (same output, same index, same next output as a twin that never saw it);
* any other ``u`` (subnormal, huge) is taken without an exception of any kind;
* within the actuator limit (|u| <= 0.1 rad, what the plant node applies) the output stays
  finite over the run (runs are short enough that the open-loop flutter does not overflow).

``python fuzz/fuzz_plant.py --runs N``: ``N`` commands, seeded random driver.
"""

from __future__ import annotations

import argparse
import math
import random
import struct
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _fuzzlib import PropertyViolation

from flutter_core.errors import NonFiniteInputError
from flutter_core.flight import FlightCondition, StoresConfiguration
from flutter_core.full_order import FullOrderPlant
from flutter_core.plant import ReducedOrderPlant
from flutter_core.sampled_plant import SampledPlant

COMMANDS = (
    math.nan,
    math.inf,
    -math.inf,
    5e-324,
    -5e-324,
    1.7976931348623157e308,
    -1e300,
    0.1,
    -0.1,
    0.0,
)
_EPISODE = 300  # commands per plant: the open-loop flutter at 1.3 Vf stays far from overflow


def _plant(rng: random.Random, seed: int) -> SampledPlant:
    if rng.random() < 0.5:
        stores = rng.choice(list(StoresConfiguration))
        speed = rng.uniform(0.5, 1.3) if stores is StoresConfiguration.CARRIED else 0.6
        return ReducedOrderPlant(condition=FlightCondition(speed, stores), seed=seed)
    config = rng.choice((1, 2, 3))
    stores = (
        StoresConfiguration.RELEASED
        if config == 2 and rng.random() < 0.5
        else (StoresConfiguration.CARRIED)
    )
    return FullOrderPlant(
        condition=FlightCondition(rng.uniform(0.8, 1.4), stores), configuration=config, seed=seed
    )


def command(rng: random.Random) -> float:
    r = rng.random()
    if r < 0.3:
        return rng.choice(COMMANDS)
    if r < 0.5:
        return struct.unpack('<d', rng.randbytes(8))[0]
    return rng.uniform(-0.1, 0.1)


def drive(inputs: int, seed: int = 0) -> dict[str, int]:
    """At least ``inputs`` commands to fresh plants (and their twins)."""
    rng = random.Random(seed)
    counts = {'commands': 0, 'rejected': 0, 'plants': 0}
    while counts['commands'] < inputs:
        plant_seed = rng.randrange(2**31)
        state = rng.getstate()
        plant, twin = _plant(rng, plant_seed), None
        rng.setstate(state)
        twin = _plant(rng, plant_seed)  # same draws: the same plant
        counts['plants'] += 1
        bounded = True
        for _ in range(_EPISODE):
            u = command(rng)
            counts['commands'] += 1
            before = (plant.output, plant.index)
            try:
                y = plant.advance(u)
            except NonFiniteInputError as error:
                if math.isfinite(u):
                    raise PropertyViolation(
                        f'{type(plant).__name__} rejected finite u={u!r}'
                    ) from error
                if (plant.output, plant.index) != before:
                    raise PropertyViolation(
                        f'{type(plant).__name__} moved on rejected u={u!r}'
                    ) from error
                counts['rejected'] += 1
                continue
            except Exception as error:
                raise PropertyViolation(f'advance({u!r}) raised {error!r}') from error
            if not math.isfinite(u):
                raise PropertyViolation(f'{type(plant).__name__} took non-finite u={u!r}')
            twin.advance(u)
            if twin.output != y and not (math.isnan(y) and math.isnan(twin.output)):
                raise PropertyViolation('a rejected command changed the plant (twin differs)')
            bounded = bounded and abs(u) <= 0.1
            if bounded and not math.isfinite(y):
                raise PropertyViolation(f'{type(plant).__name__}: y = {y!r} with |u| <= 0.1')
            if not bounded:  # after a huge command the output may overflow: start again
                break
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='fuzz_plant.py')
    parser.add_argument('--runs', type=int, default=100_000, help='commands to drive')
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args(argv)
    start = time.monotonic()
    c = drive(args.runs, args.seed)
    print(
        f'fuzz_plant: {c["commands"]} commands to {c["plants"]} plants, {c["rejected"]} '
        f'rejected as non-finite; {time.monotonic() - start:.1f} s; no violation'
    )
    return 0


if __name__ == '__main__':
    sys.exit(main())

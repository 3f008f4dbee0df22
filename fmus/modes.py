"""Natural frequencies and mode types of the bridge spans and of the cars (``trainbridge modes``).

Beside the finite-element frequencies it reports the closed forms they are checked against
(simply supported Euler–Bernoulli beam, uniform torsion) and the paper's quoted 5.12 Hz, which
cannot be obtained from its Table 1 (``docs/assumptions.md``, A8).
"""

from __future__ import annotations

import math

from .bridge.kernel import BridgeKernel, BridgeParams
from .vehicle.modes import eigen
from .vehicle.params import VehicleParams

#: The paper's first vertical frequency of a span (Yu et al. 2016, Section 3.3), for comparison.
PAPER_FIRST_VERTICAL_HZ = 5.12


def bridge_report(params: BridgeParams, n_per_kind: int = 3) -> dict:
    """Span frequencies by mode type, with the closed-form values beside them.

    Parameters
    ----------
    params : BridgeParams
    n_per_kind : int
        How many modes of each type to list.

    Returns
    -------
    dict
        ``{"span_length_m", "modes": {kind: [{"n", "frequency_hz", "closed_form_hz"}]},
        "paper_first_vertical_hz"}``.
    """
    kernel = BridgeKernel(params, n_contacts=1)
    modes = kernel.modes()
    L, m = params.span_length, params.m
    closed = {
        # f_n = (nπ/L)² √(EI/m) / 2π (simply supported Euler–Bernoulli beam)
        "vertical": lambda n: (n * math.pi / L) ** 2 * math.sqrt(params.EI_y / m) / (2 * math.pi),
        "lateral": lambda n: (n * math.pi / L) ** 2 * math.sqrt(params.EI_z / m) / (2 * math.pi),
        # f_n = (n / 2L) √(GI_t / ρI₀) (uniform torsion, both ends held in rotation)
        "torsional": lambda n: n / (2 * L) * math.sqrt(params.GI_t / (params.rho * params.I_0)),
    }
    out = {}
    for kind, formula in closed.items():
        freqs = modes.of_kind(kind)[:n_per_kind]
        out[kind] = [{"n": i + 1, "frequency_hz": float(f), "closed_form_hz": float(formula(i + 1))}
                     for i, f in enumerate(freqs)]
    return {
        "span_length_m": L,
        "n_spans": params.n_spans,
        "modes": out,
        "paper_first_vertical_hz": PAPER_FIRST_VERTICAL_HZ,
    }


def car_report(params: VehicleParams) -> list[dict]:
    """The 15 modes of a car on a rigid track: frequency, modal damping estimate, description."""
    return [{"frequency_hz": float(m.frequency_hz), "damping_ratio": float(m.damping_ratio),
             "type": m.description} for m in eigen(params)]


def report(bridge_params: dict, cars: list[dict]) -> dict:
    """Everything ``trainbridge modes`` prints.

    Parameters
    ----------
    bridge_params : dict
        ``Bridge.fmu`` parameter names → values.
    cars : list of dict
        ``Vehicle.fmu`` parameters of each car, from the front; identical cars are reported once.

    Returns
    -------
    dict
        ``{"bridge": bridge_report(...), "cars": [{"cars": [1, 8], "modes": [...]}, ...]}``.
    """
    groups: list[tuple[dict, list[int]]] = []
    for i, car in enumerate(cars, start=1):
        for params, members in groups:
            if params == car:
                members.append(i)
                break
        else:
            groups.append((dict(car), [i]))
    return {
        "bridge": bridge_report(BridgeParams(**bridge_params)),
        "cars": [{"cars": members, "modes": car_report(VehicleParams(**params))}
                 for params, members in groups],
    }

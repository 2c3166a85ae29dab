"""Simulated scenarios (demo, emulate, the fault matrix, the HIL tests): a simulated structure and the tracker settings that suit it."""

from __future__ import annotations

from dataclasses import dataclass

from gateway.errors import UsageError


@dataclass(frozen=True)
class Scenario:
    plant: str      # firmware_sim.plants scenario name
    memory: float   # estimator memory, s
    modes: tuple    # indices of the plant's modes to track (their initial frequencies are F0)
    about: str
    cycles: float = 3.0  # wavelet cycles: narrower where a strong neighbour mode is close
    params: tuple = ()   # (name, value) model parameters of the plant


SCENARIOS = {
    # 4 cycles keep the heavily damped flap mode (5 Hz, 45 % below) out of the pitch filter.
    "flutter": Scenario("flutter", 20.0, (1,), "binary wing, airspeed 170 -> 185 m/s through flutter (pitch mode)",
                        cycles=4.0),
    # The flight-test sequence, with the sensor at 60 % chord where the flap mode shows too
    # (the demo's flutter monitor fits both from the raw response).
    "flutter-steps": Scenario("flutter-steps", 20.0, (1,),
                              "binary wing flown as a flight test, test points 140 .. 178 m/s then "
                              "into flutter (pitch mode)", cycles=4.0, params=(("sensor_chord", 0.6),)),
    "rig-ramp": Scenario("rig-ramp", 6.0, (0,), "1-DOF rig, stiffness ramp 10 -> 15 Hz"),
    "rig-step": Scenario("rig-step", 6.0, (0,), "1-DOF rig, stiffness step 10 -> 12 Hz"),
    "rig": Scenario("rig", 20.0, (0,), "1-DOF rig, 10 Hz, 2 % damping"),
    "chain": Scenario("chain", 20.0, (0, 1, 2, 3, 4), "5-mass chain with a close pair of modes"),
    "chain-harmonic": Scenario("chain-harmonic", 20.0, (0, 1, 2, 3, 4),
                               "5-mass chain with a rotating machine's lines at 24 and 48 Hz"),
}


def get(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise UsageError(f"unknown scenario {name!r}; choose one of {', '.join(SCENARIOS)}")
    return SCENARIOS[name]


def simulate(name: str, duration: float | None = None, seed: int = 0):
    """(scenario, simulation, initial frequencies of the tracked modes)."""
    from firmware_sim.plants import simulate as run_plant

    sc = get(name)
    sim = run_plant(sc.plant, duration=duration, seed=seed, **dict(sc.params))
    f0s = [float(sim.truth_freq[0, k]) for k in sc.modes]
    return sc, sim, f0s

"""Throughput of vmapped MJX round trips on this machine (docs/mjx.md).

    python -m benchmarks.mjx_trip [--batches 64 256 1024] [--repeats 3]
    python -m benchmarks.mjx_trip --timestep-sweep

For each batch size: one jit compile, then the median wall time of
``--repeats`` calls of a vmapped ``TripSim.round_trip`` over a batch of
(agent, place, speed) drawn with a fixed seed. ``mixed`` draws both agents
and all their places (the while loop runs until the slowest trip, a robot
trip to RT2, arrives); ``human`` draws human trips only.

``--timestep-sweep`` runs each default round trip at several model
timesteps (one control per step) and prints its time beyond distance /
speed (the servo transients) and its difference from a 1 ms reference (the
error the control period adds).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import jax
import jax.numpy as jnp
import numpy as np

from hrcsim.dynamics import mjx_trip
from hrcsim.dynamics import room as room_lib

SEED = 0
SWEEP_TIMESTEPS_S = (0.001, 0.01, 0.02, 0.05, 0.1)  # the first is the reference
HUMAN_SPEED_RANGE_MPS = (0.7, 1.6)  # the study cells' slow and fast humans bracket 1.2 m/s


def draw(n: int, kind: str, rng: np.random.Generator):
    """(agents, places, speeds) of ``n`` trips."""
    if kind == "human":
        agents = np.full(n, room_lib.HUMAN)
    else:
        agents = rng.integers(0, len(room_lib.AGENTS), n)
    n_places = np.asarray([len(p) for p in room_lib.PLACES])[agents]
    places = (rng.random(n) * n_places).astype(np.int32)
    speeds = np.where(agents == room_lib.HUMAN, rng.uniform(*HUMAN_SPEED_RANGE_MPS, n), room_lib.ROBOT_SPEED_MPS)
    return jnp.asarray(agents, jnp.int32), jnp.asarray(places, jnp.int32), jnp.asarray(speeds, jnp.float32)


def timestep_sweep() -> None:
    room = room_lib.load()
    trips = [(a, i, p) for a, places in enumerate(room_lib.PLACES) for i, p in enumerate(places)]
    agents = jnp.asarray([a for a, _, _ in trips], jnp.int32)
    places = jnp.asarray([i for _, i, _ in trips], jnp.int32)
    speeds = jnp.asarray([room_lib.DEFAULT_SPEED_MPS[a] for a, _, _ in trips], jnp.float32)
    rows = {}
    for dt in SWEEP_TIMESTEPS_S:
        m = copy.deepcopy(room.sim_model)
        m.opt.timestep = dt
        sim = mjx_trip.TripSim(dataclasses.replace(room, sim_model=m))
        fn = jax.jit(jax.vmap(sim.round_trip, in_axes=(None, 0, 0, 0)))
        rows[dt] = jax.block_until_ready(fn(sim.home(), agents, places, speeds))
    ref = np.asarray(rows[SWEEP_TIMESTEPS_S[0]].duration_s)
    print("round trip        dist/speed_s  timestep_s  duration_s  beyond_dist/speed_s  vs_1ms_s  max_speed")
    for b, (a, _, p) in enumerate(trips):
        ideal = room.round_trip_m(a, p) / room_lib.DEFAULT_SPEED_MPS[a]
        for dt, out in rows.items():
            d = float(out.duration_s[b])
            print(f"{room_lib.AGENTS[a]:6s} {p:9s}  {ideal:12.3f}  {dt:10.3f}  {d:10.3f}  {d - ideal:19.3f}  "
                  f"{d - ref[b]:+8.3f}  {float(out.max_speed[b]):9.5f}")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batches", type=int, nargs="+", default=[64, 256, 1024])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--kinds", nargs="+", default=["mixed", "human"])
    ap.add_argument("--timestep-sweep", action="store_true")
    args = ap.parse_args(argv)
    if args.timestep_sweep:
        timestep_sweep()
        return

    sim = mjx_trip.TripSim()
    home = sim.home()
    dt = sim.room.timestep
    fn = jax.jit(jax.vmap(sim.round_trip, in_axes=(None, 0, 0, 0)))
    print(f"device {jax.devices()[0].device_kind}, timestep {dt} s")
    print("kind    batch  compile_s  median_s  trips/s  mean_steps/trip  slowest_steps  steps/s(all trips)")
    for kind in args.kinds:
        for n in args.batches:
            a, p, v = draw(n, kind, np.random.default_rng(SEED))
            t0 = time.perf_counter()
            fn.lower(home, a, p, v).compile()
            compile_s = time.perf_counter() - t0
            times = []
            for _ in range(args.repeats + 1):  # the first call warms the cache of the compiled function
                t0 = time.perf_counter()
                out = jax.block_until_ready(fn(home, a, p, v))
                times.append(time.perf_counter() - t0)
            med = float(np.median(times[1:]))
            steps = np.asarray(out.duration_s) / dt
            # Under vmap each leg's while loop runs until the batch's slowest leg arrives.
            assert bool(np.asarray(out.arrived).all())
            iters = float(steps.max())
            print(f"{kind:7s} {n:5d}  {compile_s:9.1f}  {med:8.3f}  {n / med:7.0f}  {steps.mean():15.0f}  "
                  f"{iters:10.0f}  {steps.sum() / med:10.0f}")


if __name__ == "__main__":
    main()

"""Speed of the audio pipeline: binaural RIR + convolution + spectrogram, per observation.

For each scene family (``replica_like`` at 44.1 kHz, ``mp3d_like`` at 16 kHz) this takes the
first generated home with at least four rooms, draws random (source node, receiver node,
heading) triples from its navigation graph and times, on one thread:

* **uncached**: :meth:`BinauralHearing.spectrogram` for triples never seen before, so each
  call computes the image list, renders the RIR, its FFT, the convolution and the
  spectrogram (the clip's spectrum is cached, as it is for a whole episode);
* **cached**: the same calls again (a dictionary look-up);
* **reference**: a plain pipeline on the same RIRs: ``scipy.signal.fftconvolve`` (first
  ``len(clip)`` samples kept) + ``scipy.signal.stft`` (n_fft 512, hop 160, Hann 400
  zero-padded, even-extended edges) + the same 4 x 4 pooling and log1p, against this
  package's convolution + spectrogram on the same RIRs;
* optionally **pyroomacoustics** (if installed): ``Room.compute_rir`` with image sources of
  the same order on the same plan (walls extruded to the ceiling, floor and ceiling slabs),
  two omnidirectional microphones 18 cm apart, no HRTFs and no late tail.

Figures are medians of per-call times (the machine may be shared, so single runs are noisy).
Run it with ``python -m sb3_davnav.benchmarks.audio`` (add ``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import scipy.signal

from sb3_davnav.datasets.embedded import FAMILIES
from sb3_davnav.world.acoustics import BinauralRIRModel
from sb3_davnav.world.floorplan import FloorPlan, generate_floorplan
from sb3_davnav.world.hearing import BinauralHearing, convolve_binaural
from sb3_davnav.world.scene import build_graph
from sb3_davnav.world.spectrogram import HOP_LENGTH, N_FFT, WIN_LENGTH, binaural_spectrogram

__all__ = ["main", "pyroomacoustics_ms_per_rir", "reference_spectrogram", "run"]

_MIN_ROOMS = 4  # "multi-room": a home with at least this many rooms


def _multi_room_plan(family: str, seed: int) -> FloorPlan:
    """The first plan of ``family`` from seed ``seed`` on with at least ``_MIN_ROOMS`` rooms."""
    params = FAMILIES[family].params
    for s in range(seed, seed + 1000):
        plan = generate_floorplan(params, s)
        if len(plan.rooms) >= _MIN_ROOMS:
            return plan
    raise RuntimeError(f"no {family} plan with {_MIN_ROOMS} rooms in seeds {seed}..{seed + 999}")


def _clip(sample_rate: int) -> np.ndarray:
    """A one-second training sound from the default bank (white noise if it is unavailable)."""
    try:
        from sb3_davnav.world.sounds import SoundBank

        bank = SoundBank.default()
        return np.asarray(bank.get(bank.names("heard")[0], sample_rate), dtype=np.float32)
    except (ImportError, AttributeError, ValueError):
        return np.random.default_rng(0).standard_normal(sample_rate).astype(np.float32) * 0.1


_WINDOW = np.zeros(N_FFT)
_WINDOW[(N_FFT - WIN_LENGTH) // 2 : (N_FFT + WIN_LENGTH) // 2] = scipy.signal.get_window("hann", WIN_LENGTH)


def reference_spectrogram(sound: np.ndarray, rir: np.ndarray) -> np.ndarray:
    """The plain pipeline: ``fftconvolve`` + ``scipy.signal.stft`` + 4 x 4 mean pooling
    (zero-padded edge blocks) + log1p, float32 (65, T, 2). For timing comparisons."""
    n = len(sound)
    audio = scipy.signal.fftconvolve(sound[None, :], rir, axes=-1)[:, :n]
    _, _, z = scipy.signal.stft(
        audio, window=_WINDOW, nperseg=N_FFT, noverlap=N_FFT - HOP_LENGTH,
        boundary="even", padded=False, scaling="psd",
    )
    mag = np.abs(z)  # (2, 257, frames); the scale differs from SoundSpaces' (timing only)
    bins, frames = mag.shape[1], mag.shape[2]
    padded = np.zeros((2, -(-bins // 4) * 4, -(-frames // 4) * 4))
    padded[:, :bins, :frames] = mag
    pooled = padded.reshape(2, padded.shape[1] // 4, 4, padded.shape[2] // 4, 4).mean(axis=(2, 4))
    return np.log1p(pooled).transpose(1, 2, 0).astype(np.float32)


def _pra_walls(plan: FloorPlan, absorption: float) -> list:
    import pyroomacoustics as pra

    h = plan.ceiling_height
    a = np.array([absorption], dtype=np.float32)
    s = np.array([0.0], dtype=np.float32)
    walls = []
    for x0, y0, x1, y1 in np.asarray(plan.walls):
        corners = np.array([[x0, x1, x1, x0], [y0, y1, y1, y0], [0, 0, h, h]], dtype=np.float32)
        walls.append(pra.wall_factory(corners, a, s))
    w, length = plan.width, plan.length
    floor = np.array([[0, 0, w, w], [0, length, length, 0], [0, 0, 0, 0]], dtype=np.float32)
    ceiling = np.array([[0, w, w, 0], [0, 0, length, length], [h, h, h, h]], dtype=np.float32)
    walls += [pra.wall_factory(floor, a, s), pra.wall_factory(ceiling, a, s)]
    return walls


def pyroomacoustics_ms_per_rir(
    plan: FloorPlan,
    sample_rate: int,
    pairs: Sequence[tuple[np.ndarray, np.ndarray]],
    max_order: int = 3,
    absorption: float = 0.25,
) -> dict:
    """Median ms of pyroomacoustics' ``compute_rir`` per pair (two omnidirectional mics at
    1.5 m, 18 cm apart) and how many pairs raised. Raises ImportError without the package.

    Its inside-the-room test rejects points in a plan with interior walls, so it is
    bypassed here (every node is inside by construction)."""
    import pyroomacoustics as pra

    walls = _pra_walls(plan, absorption)
    times, failures = [], 0
    for source, receiver in pairs:
        room = pra.Room(walls, fs=sample_rate, max_order=max_order)
        room.is_inside = lambda *args, **kwargs: True
        room.add_source([float(source[0]), float(source[1]), 1.5])
        rx, ry = float(receiver[0]), float(receiver[1])
        room.add_microphone_array(np.array([[rx, ry + 0.09, 1.5], [rx, ry - 0.09, 1.5]]).T)
        start = time.perf_counter()
        try:
            room.compute_rir()
        except Exception:  # LCAV/pyroomacoustics#441 and friends: count, do not stop
            failures += 1
            continue
        times.append(time.perf_counter() - start)
    return {
        "ms_per_rir": float(np.median(times) * 1e3) if times else float("nan"),
        "failures": failures,
        "pairs": len(pairs),
    }


def _median_ms(fn: Callable[[Any], object], items: Sequence) -> float:
    times = []
    for item in items:
        start = time.perf_counter()
        fn(item)
        times.append(time.perf_counter() - start)
    return float(np.median(times) * 1e3)


def _triples(rng: np.random.Generator, positions: np.ndarray, count: int) -> list[tuple[Any, Any, float]]:
    """``count`` random (source position, receiver position, heading) triples on the graph's nodes."""
    nodes = rng.integers(len(positions), size=(count, 2))
    heads = 90.0 * rng.integers(4, size=count)
    return [(positions[i], positions[j], float(h)) for (i, j), h in zip(nodes, heads)]


def _warm(model: BinauralRIRModel, hearing: BinauralHearing, plan: FloorPlan, positions: np.ndarray,
          clip: np.ndarray) -> None:
    """Build what a running env has built already: the door paths of every pair of rooms (once
    per model), the FFT plans and the clip's spectrum."""
    rooms = plan.room_of(positions[:, 0], positions[:, 1])
    one_per_room = [positions[np.argmax(rooms == k)] for k in np.unique(rooms)]
    for s in one_per_room:
        for r in one_per_room:
            model.arrivals(s, r)
    hearing.hear(clip, positions[0], positions[-1], 0.0, "clip")


def _time_hearing(
    model: BinauralRIRModel, hearing: BinauralHearing, clip: np.ndarray, calls: list
) -> tuple[float, float, float]:
    """Per ``calls`` (fresh caches): uncached and cached spectrograms per second and the median
    ms of the RIR alone."""
    model.clear_cache()
    hearing._rir_spectra.clear()
    hearing._spectrograms.clear()
    ms = _median_ms(lambda t: hearing.spectrogram(clip, t[0], t[1], t[2], "clip"), calls)
    uncached = 1e3 / ms
    ms = _median_ms(lambda t: hearing.spectrogram(clip, t[0], t[1], t[2], "clip"), calls)
    cached = 1e3 / ms
    model.clear_cache()
    return uncached, cached, _median_ms(lambda t: model.rir(t[0], t[1], t[2]), calls)


def _time_pyroomacoustics(model: BinauralRIRModel, plan: FloorPlan, rate: int, pairs: list) -> dict | None:
    """:func:`pyroomacoustics_ms_per_rir` on ``pairs`` beside this model's ms per RIR on the same
    pairs; None without pyroomacoustics."""
    try:
        result = pyroomacoustics_ms_per_rir(plan, rate, pairs, model.max_order, model.absorption)
        model.clear_cache()
        result["max_order"] = model.max_order
        result["ours_ms_per_rir_same_pairs"] = _median_ms(lambda p: model.rir(p[0], p[1], 0.0), pairs)
    except ImportError:
        return None
    return result


def _plan_figures(plan: FloorPlan, positions: np.ndarray) -> dict:
    return {
        "plan_seed": plan.seed,
        "plan_area_m2": plan.area,
        "plan_rooms": len(plan.rooms),
        "plan_walls": int(len(plan.walls)),
        "plan_doorways": len(plan.doorways),
        "graph_nodes": int(len(positions)),
    }


def run(
    family: str = "replica_like",
    num_calls: int = 300,
    repeats: int = 5,
    seed: int = 0,
    compare_pyroomacoustics: bool = True,
    pyroomacoustics_pairs: int = 30,
) -> dict:
    """Time the audio pipeline on one family's first multi-room home (see the module doc).

    Returns a dict with ``uncached_per_s``, ``cached_per_s`` (medians over repeats of the
    median per-call time), ``rir_ms`` (image list + rendering), ``ours_conv_spec_ms`` and
    ``reference_conv_spec_ms`` on the same RIRs and their ratio ``reference_over_ours``,
    ``pyroomacoustics`` (or None), every repeat's figure and the plan's size.
    """
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {sorted(FAMILIES)}, got {family!r}")
    if num_calls < 1:
        raise ValueError(f"num_calls must be >= 1, got {num_calls}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    fam = FAMILIES[family]
    rate = fam.sample_rate
    plan = _multi_room_plan(family, seed)
    _, positions, _ = build_graph(plan, fam.grid_size)
    clip = _clip(rate)
    rng = np.random.default_rng(seed)

    start = time.perf_counter()
    model = BinauralRIRModel(plan, rate)
    setup_ms = (time.perf_counter() - start) * 1e3
    hearing = BinauralHearing(model)
    _warm(model, hearing, plan, positions, clip)
    uncached, cached, rir_ms = [], [], []
    for _ in range(repeats):
        u, c, r = _time_hearing(model, hearing, clip, _triples(rng, positions, num_calls))
        uncached.append(u)
        cached.append(c)
        rir_ms.append(r)

    rirs = [model.rir(s, r, h) for s, r, h in _triples(rng, positions, min(num_calls, 100))]
    ours, reference = [], []
    for _ in range(repeats):
        ours.append(_median_ms(lambda h: binaural_spectrogram(convolve_binaural(clip, h)), rirs))
        reference.append(_median_ms(lambda h: reference_spectrogram(clip, h), rirs))
    pra_result = None
    if compare_pyroomacoustics:
        pairs = [(s, r) for s, r, _ in _triples(rng, positions, pyroomacoustics_pairs)]
        pra_result = _time_pyroomacoustics(model, plan, rate, pairs)

    per_s = float(np.median(uncached))
    return {
        "family": family,
        "sample_rate": rate,
        "uncached_per_s": per_s,
        "uncached_ms": 1e3 / per_s,
        "cached_per_s": float(np.median(cached)),
        "rir_ms": float(np.median(rir_ms)),
        "ours_conv_spec_ms": float(np.median(ours)),
        "reference_conv_spec_ms": float(np.median(reference)),
        "reference_over_ours": float(np.median(reference) / np.median(ours)),
        "model_setup_ms": setup_ms,
        "pyroomacoustics": pra_result,
        "repeats_uncached_per_s": uncached,
        "repeats_cached_per_s": cached,
        "num_calls": num_calls,
        "repeats": repeats,
        **_plan_figures(plan, positions),
    }


def main(quick: bool = False, compare_pyroomacoustics: bool = True) -> dict:
    """Print the audio pipeline figures for both scene families (``sb3-davnav bench audio``)."""
    try:
        import torch

        torch.set_num_threads(1)  # nothing here uses torch; keep imports elsewhere polite
    except ImportError:
        pass
    num_calls, repeats = (60, 2) if quick else (300, 5)
    results = {}
    for family in FAMILIES:
        r = run(family, num_calls=num_calls, repeats=repeats, compare_pyroomacoustics=compare_pyroomacoustics)
        results[family] = r
        print(
            f"audio [{family}: {r['sample_rate']} Hz, {r['plan_area_m2']:.0f} m^2, {r['plan_rooms']} rooms, "
            f"{r['plan_walls']} walls, {r['plan_doorways']} doorways, seed {r['plan_seed']}]\n"
            f"  uncached RIR + convolution + spectrogram: {r['uncached_per_s']:.0f}/s "
            f"({r['uncached_ms']:.2f} ms; RIR alone {r['rir_ms']:.3f} ms)\n"
            f"  cached: {r['cached_per_s']:.0f}/s\n"
            f"  same RIRs, convolution + spectrogram: ours {r['ours_conv_spec_ms']:.2f} ms, "
            f"fftconvolve + stft {r['reference_conv_spec_ms']:.2f} ms "
            f"(reference / ours = {r['reference_over_ours']:.2f})\n"
            f"  model set-up {r['model_setup_ms']:.0f} ms; medians of {repeats} x {num_calls} calls, one core"
        )
        pra = r["pyroomacoustics"]
        if pra is not None:
            print(
                f"  pyroomacoustics compute_rir (order {pra['max_order']}, 2 omni mics): "
                f"{pra['ms_per_rir']:.2f} ms/RIR, "
                f"{pra['failures']}/{pra['pairs']} pairs raised; this model on the same pairs "
                f"{pra['ours_ms_per_rir_same_pairs']:.3f} ms/RIR"
            )
    return results


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run (few calls, 2 repeats)")
    parser.add_argument("--no-pyroomacoustics", action="store_true", help="skip the comparison")
    args = parser.parse_args()
    main(quick=args.quick, compare_pyroomacoustics=not args.no_pyroomacoustics)

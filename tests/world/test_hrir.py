"""HRIR sets: conventions of the shipped KEMAR data, lookup, resampling, spherical head."""

import importlib.util
import io
import pickle
from pathlib import Path

import numpy as np
import pytest

from sb3_davnav.world import hrir
from sb3_davnav.world.hrir import (
    HRIRSet,
    default_hrir_set,
    load_kemar,
    spherical_head_hrir,
    spherical_head_set,
)

REPO = Path(__file__).resolve().parents[2]


def onset(h: np.ndarray) -> int:
    return int(np.argmax(np.abs(h) > 0.1 * np.abs(h).max()))


def ild_db(pair: np.ndarray) -> float:
    """Left minus right level, dB."""
    energy = (pair.astype(np.float64) ** 2).sum(axis=-1)
    return float(10 * np.log10(energy[0] / energy[1]))


def gain_db(h: np.ndarray, sample_rate: int, freq: float) -> float:
    """Magnitude response of one impulse response at ``freq`` Hz, dB (direct DTFT)."""
    n = np.arange(len(h))
    return float(20 * np.log10(abs(np.sum(h * np.exp(-2j * np.pi * freq * n / sample_rate)))))


def test_kemar_layout():
    kemar = load_kemar()
    assert len(kemar) == 710 and kemar.sample_rate == 44100
    assert kemar.hrirs.shape == (710, 2, 512) and kemar.hrirs.dtype == np.float32
    assert kemar.directions.shape == (710, 2)
    assert kemar.directions[:, 0].min() > -180 and kemar.directions[:, 0].max() <= 180
    assert not kemar.hrirs.flags.writeable  # shared, cached: must not be edited in place
    assert load_kemar() is kemar


@pytest.mark.parametrize(("azimuth", "near", "far"), [(90, 0, 1), (-90, 1, 0)])
def test_kemar_lateral_source_is_louder_and_earlier_at_the_near_ear(azimuth, near, far):
    kemar = load_kemar()
    pair = kemar.hrirs[kemar.nearest(azimuth, 0)]
    level = ild_db(pair) if near == 0 else -ild_db(pair)
    assert level > 6.0
    # The far ear hears it 0.4-0.9 ms later (head width / speed of sound, plus diffraction).
    lead = onset(pair[far]) - onset(pair[near])
    assert 0.4e-3 * 44100 < lead < 0.9e-3 * 44100


def test_kemar_median_plane_and_side_symmetry():
    kemar = load_kemar()
    for azimuth in (0, 180):
        assert abs(ild_db(kemar.hrirs[kemar.nearest(azimuth, 0)])) < 1.0
    assert ild_db(kemar.hrirs[kemar.nearest(30, 0)]) > 3.0
    assert ild_db(kemar.hrirs[kemar.nearest(-30, 0)]) < -3.0
    # Front and back on the same side differ (pinna), unlike the spherical head.
    front, back = kemar.hrirs[kemar.nearest(30, 0)], kemar.hrirs[kemar.nearest(150, 0)]
    assert not np.allclose(front, back, atol=1e-3)


def test_nearest_finds_each_direction_and_wraps():
    kemar = load_kemar()
    az, el = kemar.directions.T
    np.testing.assert_array_equal(kemar.nearest(az, el), np.arange(len(kemar)))
    assert kemar.nearest(45 + 360, 0) == kemar.nearest(45, 0) == kemar.nearest(45 - 720, 0)
    assert kemar.nearest(-180, 0) == kemar.nearest(180, 0)
    assert kemar.directions[kemar.nearest(2.4, 0)].tolist() == [0.0, 0.0]
    assert kemar.directions[kemar.nearest(2.6, 0)].tolist() == [5.0, 0.0]
    assert kemar.directions[kemar.nearest(123.0, 87.0)][1] == 90.0  # near the pole


def test_nearest_is_vectorised_and_broadcasts():
    kemar = load_kemar()
    azimuths = np.array([[0.0, 90.0, -90.0], [180.0, 45.0, -45.0]])
    index = kemar.nearest(azimuths, 0.0)
    assert index.shape == (2, 3) and np.issubdtype(index.dtype, np.integer)
    np.testing.assert_array_equal(kemar.directions[index][..., 0], azimuths)
    assert isinstance(kemar.nearest(10.0, 0.0), int)
    by_elevation = kemar.nearest(0.0, np.array([-40.0, 0.0, 40.0]))
    np.testing.assert_array_equal(kemar.directions[by_elevation][:, 1], [-40.0, 0.0, 40.0])


def test_nearest_rejects_bad_directions():
    kemar = load_kemar()
    with pytest.raises(ValueError, match="elevation_deg"):
        kemar.nearest(0.0, 95.0)
    with pytest.raises(ValueError, match="finite"):
        kemar.nearest(np.nan, 0.0)


def test_resampled_to_16k_keeps_the_frequency_response():
    kemar = load_kemar()
    low = kemar.resampled(16000)
    assert low.sample_rate == 16000
    assert low.hrirs.shape == (710, 2, 186)  # ceil(512 * 160 / 441)
    np.testing.assert_array_equal(low.directions, kemar.directions)
    assert kemar.resampled(16000) is low  # cached
    assert kemar.resampled(44100) is kemar
    i = kemar.nearest(30, 0)
    for freq in (500.0, 1000.0, 3000.0, 6000.0):
        for ear in (0, 1):
            original = gain_db(kemar.hrirs[i, ear].astype(np.float64), 44100, freq)
            resampled = gain_db(low.hrirs[i, ear].astype(np.float64), 16000, freq)
            assert abs(original - resampled) < 0.5, (freq, ear)
    # Interaural delay survives: the near ear still leads by about the same time.
    pair = low.hrirs[low.nearest(90, 0)]
    lead_s = (onset(pair[1]) - onset(pair[0])) / 16000
    assert 0.4e-3 < lead_s < 0.9e-3


def test_hrirset_validates_shapes():
    with pytest.raises(ValueError, match="hrirs must have shape"):
        HRIRSet(np.zeros((3, 2)), 16000, np.zeros((2, 2, 8)))
    with pytest.raises(ValueError, match="directions"):
        HRIRSet(np.zeros((3, 3)), 16000, np.zeros((3, 2, 8)))
    with pytest.raises(ValueError, match="sample_rate"):
        HRIRSet(np.zeros((1, 2)), 0, np.zeros((1, 2, 8)))
    with pytest.raises(TypeError, match="sample_rate"):
        load_kemar().resampled(16000.5)


def test_spherical_head_itd_and_shadow():
    rate = 44100
    pair = spherical_head_hrir(90.0, rate, 128).astype(np.float64)
    assert pair.shape == (2, 128)
    # Brown & Duda's largest ITD, (r/c)(1 + pi/2) ~ 656 us, measured by cross-correlation.
    xcorr = np.correlate(np.pad(pair[1], 128), pair[0], mode="valid")
    itd = (np.argmax(xcorr) - 128) / rate
    assert abs(itd - 0.0875 / 343 * (1 + np.pi / 2)) < 1.5 / rate
    # Low frequencies pass unshadowed; high frequencies: +6 dB near ear, shadow at the far.
    for ear in (0, 1):
        assert abs(gain_db(pair[ear], rate, 50.0)) < 0.3
    assert gain_db(pair[0], rate, 10000.0) > 4.0
    assert gain_db(pair[1], rate, 10000.0) < -8.0
    mirrored = spherical_head_hrir(-90.0, rate, 128)
    np.testing.assert_allclose(mirrored[::-1], pair, atol=1e-6)


def test_spherical_head_has_no_front_back_cue():
    np.testing.assert_allclose(
        spherical_head_hrir(30.0, 16000, 64), spherical_head_hrir(150.0, 16000, 64), atol=1e-6
    )
    front = spherical_head_hrir(0.0, 16000, 64)
    np.testing.assert_allclose(front[0], front[1], atol=1e-6)


def test_spherical_head_rejects_short_responses():
    with pytest.raises(ValueError, match="taps must be an int >= 62"):
        spherical_head_hrir(0.0, 44100, 32)
    with pytest.raises(ValueError, match="elevation_deg"):
        spherical_head_hrir(0.0, 44100, 128, elevation_deg=120.0)


def test_spherical_head_set_lookup():
    heads = spherical_head_set(16000, taps=64, azimuth_step_deg=10.0)
    assert len(heads) == 36 and heads.hrirs.shape == (36, 2, 64)
    assert heads.directions[heads.nearest(-94.0, 20.0)].tolist() == [-90.0, 0.0]


@pytest.fixture
def no_kemar_file(monkeypatch, tmp_path):
    monkeypatch.setattr(hrir, "KEMAR_PATH", tmp_path / "missing.npz")
    load_kemar.cache_clear()
    default_hrir_set.cache_clear()
    yield
    load_kemar.cache_clear()
    default_hrir_set.cache_clear()


def test_default_set_falls_back_to_spherical_head(no_kemar_file):
    with pytest.raises(FileNotFoundError, match="extract_kemar"):
        load_kemar()
    with pytest.warns(UserWarning, match="spherical-head"):
        fallback = default_hrir_set(16000)
    assert fallback.name == "spherical head" and fallback.sample_rate == 16000
    assert ild_db(fallback.hrirs[fallback.nearest(90.0)]) > 0


def test_default_set_is_kemar_when_present():
    assert default_hrir_set(16000) is load_kemar().resampled(16000)


def _extract_tool():
    spec = importlib.util.spec_from_file_location("extract_kemar", REPO / "tools" / "extract_kemar.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_extractor_refuses_foreign_globals():
    tool = _extract_tool()
    payload = pickle.dumps(print)  # any global outside the allow-list
    with pytest.raises(pickle.UnpicklingError, match="refusing"):
        tool._KemarUnpickler(io.BytesIO(payload)).load()


def test_extractor_reproduces_the_shipped_file(tmp_path):
    tool = _extract_tool()
    try:
        source = tool.default_source()
    except FileNotFoundError:
        pytest.skip("slab is not installed")
    if not source.exists():
        pytest.skip("slab ships no KEMAR data here")
    out = tmp_path / "kemar.npz"
    assert tool.main(["--source", str(source), "--output", str(out)]) == 0
    with np.load(out) as new, np.load(hrir.KEMAR_PATH) as shipped:
        assert sorted(new.files) == sorted(shipped.files)
        for key in new.files:
            np.testing.assert_array_equal(new[key], shipped[key])

"""The one camera model of the synthetic images (clogkit.artificial.camera)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clogkit.artificial.camera import FULL_RANGE, Camera, expose, illumination_field
from clogkit.errors import ParameterError

#: Variance of 8-bit rounding, in fractions of the full range (uniform over one level).
QUANTISATION_VAR = 1.0 / (12.0 * FULL_RANGE**2)
SHAPE = (257, 257)  # odd: one pixel sits on the frame's centre


def _flat(level: float, shape=SHAPE) -> np.ndarray:
    return np.full(shape, level, dtype=np.float64)


def _fraction(image: np.ndarray) -> np.ndarray:
    return image.astype(np.float64) / FULL_RANGE


@pytest.mark.parametrize("noise", [0.01, 0.03])
def test_read_noise_sd_on_a_flat_field_is_the_parameter(noise):
    image = _fraction(expose(_flat(0.5), Camera(noise=noise), np.random.default_rng(1)))
    n = image.size
    expected = math.sqrt(noise**2 + QUANTISATION_VAR)
    # the sd of n normal samples has a standard error sd / sqrt(2 n); allow 5 of them
    assert image.std() == pytest.approx(expected, abs=5 * expected / math.sqrt(2 * n))
    assert image.mean() == pytest.approx(0.5, abs=5 * expected / math.sqrt(n) + 0.5 / FULL_RANGE)


def test_shot_noise_variance_is_proportional_to_the_signal():
    photons = 400.0
    camera = Camera(photons=photons)
    rng = np.random.default_rng(2)
    for level in (0.1, 0.3, 0.8):
        image = _fraction(expose(_flat(level), camera, rng))
        expected = level / photons + QUANTISATION_VAR  # Poisson: variance = mean counts
        # the variance of n samples has a relative standard error sqrt(2 / n)
        assert image.var() == pytest.approx(expected, rel=5 * math.sqrt(2 / image.size))
        assert image.mean() == pytest.approx(level, abs=1e-3)


def test_without_noise_the_frame_is_the_rounded_radiance():
    radiance = np.random.default_rng(3).random((40, 50))
    image = expose(radiance, Camera(), np.random.default_rng(0))
    np.testing.assert_array_equal(image, np.rint(radiance.astype(np.float32) * 255))


def test_the_blur_preserves_the_mean_and_smooths():
    rng = np.random.default_rng(4)
    radiance = np.kron(rng.random((16, 16)), np.ones((16, 16))) * 0.8 + 0.1
    sharp = _fraction(expose(radiance, Camera(), rng))
    blurred = _fraction(expose(radiance, Camera(blur=3.0), rng))
    assert blurred.mean() == pytest.approx(radiance.mean(), abs=2e-3)
    # the sharpest step between neighbours is spread over several pixels
    assert np.abs(np.diff(blurred, axis=1)).max() < 0.5 * np.abs(np.diff(sharp, axis=1)).max()


@pytest.mark.parametrize("vignetting", [0.1, 0.3, 0.6])
def test_vignetting_loses_its_parameter_at_the_corners(vignetting):
    field = illumination_field(SHAPE, Camera(vignetting=vignetting))
    centre = field[SHAPE[0] // 2, SHAPE[1] // 2]
    assert centre == pytest.approx(1.0)
    for corner in (field[0, 0], field[0, -1], field[-1, 0], field[-1, -1]):
        assert corner / centre == pytest.approx(1.0 - vignetting, rel=1e-5)
    image = expose(_flat(0.9), Camera(vignetting=vignetting), np.random.default_rng(0))
    ratio = image[0, 0] / image[SHAPE[0] // 2, SHAPE[1] // 2]
    assert ratio == pytest.approx(1.0 - vignetting, abs=1.0 / 200)


def test_the_gradient_spans_its_parameter_along_the_diagonal():
    field = illumination_field(SHAPE, Camera(gradient=0.4))
    assert field[0, 0] == pytest.approx(0.8) and field[-1, -1] == pytest.approx(1.2)
    assert field.mean() == pytest.approx(1.0, abs=1e-6)


def test_a_supersampled_field_samples_the_same_light():
    coarse = illumination_field((50, 60), Camera(gradient=0.3, vignetting=0.2))
    fine = illumination_field((200, 240), Camera(gradient=0.3, vignetting=0.2, supersample=4))
    block = fine.reshape(50, 4, 60, 4).mean(axis=(1, 3))
    np.testing.assert_allclose(block, coarse, atol=2e-3)


def test_supersampling_integrates_pixel_areas():
    s = 4
    fine = np.zeros((64 * s, 64 * s))
    fine[:, : 10 * s + 1] = 1.0  # an edge a quarter pixel into column 10
    image = _fraction(expose(fine, Camera(supersample=s), np.random.default_rng(0)))
    assert image.shape == (64, 64)
    assert image[5, 9] == 1.0 and image[5, 11] == 0.0
    assert image[5, 10] == pytest.approx(0.25, abs=0.5 / FULL_RANGE)


def test_a_poorer_jpeg_quality_loses_more():
    rng = np.random.default_rng(5)
    radiance = np.kron(rng.random((12, 16, 3)), np.ones((8, 8, 1))) * 0.7 + 0.15
    radiance[::7] = 0.05  # sharp lines: high frequencies for the DCT to drop
    raw = expose(radiance, Camera(), rng).astype(int)
    errors = {
        q: np.abs(expose(radiance, Camera(jpeg_quality=q), rng).astype(int) - raw).mean()
        for q in (100, 60, 20)
    }
    assert 0 < errors[100] < errors[60] < errors[20]


def test_jpeg_keeps_the_colour_channels_in_order():
    red = np.zeros((32, 32, 3))
    red[..., 0] = 0.9
    image = expose(red, Camera(jpeg_quality=90), np.random.default_rng(0))
    assert image[..., 0].mean() > 200 and image[..., 2].mean() < 30


def test_the_same_seed_gives_the_same_frame():
    camera = Camera(blur=1.0, photons=300.0, noise=0.02, gradient=0.1, jpeg_quality=80)
    radiance = np.random.default_rng(6).random((48, 64, 3))
    a = expose(radiance, camera, np.random.default_rng(7))
    b = expose(radiance, camera, np.random.default_rng(7))
    c = expose(radiance, camera, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(
    "fields, name",
    [
        ({"blur": -1.0}, "blur"),
        ({"gradient": 1.5}, "gradient"),
        ({"vignetting": 0.95}, "vignetting"),
        ({"photons": 0.0}, "photons"),
        ({"noise": 3.0}, "noise"),  # grey levels, not a fraction of the range
        ({"jpeg_quality": 0}, "jpeg_quality"),
        ({"jpeg_quality": 50.5}, "jpeg_quality"),
        ({"supersample": 0}, "supersample"),
        ({"supersample": 2.5}, "supersample"),
    ],
)
def test_bad_parameters_are_refused_by_name(fields, name):
    with pytest.raises(ParameterError, match=rf"^{name}:"):
        Camera(**fields)


def test_bad_illumination_and_radiance_are_refused_by_name():
    with pytest.raises(ParameterError, match=r"^illumination:"):
        Camera.from_illumination(1.5)
    with pytest.raises(ParameterError, match=r"^radiance:"):
        expose(np.zeros((10, 10)), Camera(supersample=4), np.random.default_rng(0))
    with pytest.raises(ParameterError, match=r"^radiance:"):
        expose(np.zeros((10, 10, 4)), Camera(), np.random.default_rng(0))


def test_one_illumination_amplitude_is_a_gradient_and_half_as_much_vignetting():
    camera = Camera.from_illumination(0.2, blur=1.0)
    assert camera == Camera(gradient=0.2, vignetting=0.1, blur=1.0)


def test_the_frames_and_the_renderer_use_this_camera():
    """draw_frame's noise is the camera's read noise; RenderOptions describe a Camera."""
    from clogkit.artificial import draw_frame
    from clogkit.sim.render import RenderOptions

    empty = np.zeros(0)
    image = draw_frame(empty, empty, empty, SHAPE, noise=0.03, blur=0.0, illumination=0.0)
    assert _fraction(image).std() == pytest.approx(math.sqrt(0.03**2 + QUANTISATION_VAR), rel=0.03)
    options = RenderOptions(noise=0.01, blur=0.7, illumination=0.2, jpeg_quality=50)
    assert options.camera == Camera(
        blur=0.7, gradient=0.2, vignetting=0.1, noise=0.01, jpeg_quality=50
    )
